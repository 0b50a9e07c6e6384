// Bundle adjustment is one implementation (the solver's bundle_tracks) behind
// both shells: proxies dropped together on the page are bundle-adjusted to
// the poses `proxypose bundle` writes for the CLI's tracks of the same files.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { start, newPage, waitTrack, generatedCases, cliTool, WORK } from './helpers.mjs';

let env;
before(async () => {
  env = await start();
});
after(async () => {
  await env?.browser.close();
  await env?.server.close();
});

/** Largest difference between two bundled tracks' poses (R entries, t). */
function poseDiff(a, b) {
  assert.equal(a.frames.length, b.frames.length);
  let d = 0;
  a.frames.forEach((f, i) => {
    const g = b.frames[i];
    for (let r = 0; r < 3; r++) {
      d = Math.max(d, Math.abs(f.t[r] - g.t[r]));
      for (let c = 0; c < 3; c++) d = Math.max(d, Math.abs(f.R[r][c] - g.R[r][c]));
    }
  });
  return d;
}

test('the page bundle-adjusts dropped proxies to the poses `proxypose bundle` gives', async () => {
  // Two proxies of one camera: a generated case and a noisier one of the
  // same size and length (bundle adjustment treats them as one surface).
  const all = generatedCases();
  const a = all.find((c) => c.name === 'soft');
  const b = all.find((c) => c.name === 'noise-1');
  const dir = path.join(WORK, 'bundle');
  fs.mkdirSync(dir, { recursive: true });
  const cli = cliTool();
  // No --query: the page given several files finds each one's query in
  // frame 1, and so does the CLI.
  const tracks = [a, b].map((c) => {
    const out = path.join(dir, `${c.name}.json`);
    execFileSync(cli, ['track', c.video, '--fov-deg', '45', '--out', out], { stdio: 'ignore' });
    return out;
  });
  const outDir = path.join(dir, 'out');
  fs.rmSync(outDir, { recursive: true, force: true });
  execFileSync(cli, ['bundle', ...tracks, '--out', outDir], { stdio: 'ignore' });
  const native = tracks.map((t) => JSON.parse(fs.readFileSync(path.join(outDir, path.basename(t)), 'utf8')));

  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(`${env.url}/index.html?no-sw`);
    await page.setInputFiles('#proxy-input', [a.video, b.video]);
    await waitTrack(page);
    const bundled = await page.evaluate(() => document.querySelector('proxypose-viewer').tracks);
    assert.equal(bundled.length, 2);
    const d = Math.max(poseDiff(bundled[0], native[0]), poseDiff(bundled[1], native[1]));
    console.log(`# bundle: page vs proxypose bundle, largest pose difference ${d.toExponential(2)}`);
    assert.equal(d, 0, `bundled poses differ by ${d}`);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});
