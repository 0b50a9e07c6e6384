// Chaining is one implementation (the solver's chain_tracks) behind both
// shells: a long video's window proxies dropped on the page, in order or
// with their windows.json, give the track `proxypose chain` writes for the
// same files, frame for frame; bad windows are one error with nothing shown.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { start, newPage, waitTrack, compareTracks, cliTool, chainWindowsTool, OUT, WORK } from './helpers.mjs';

let env;
let dir;
let windows;
before(async () => {
  env = await start();
  // Three windows of a 120-frame trajectory (49 frames overlapping by one),
  // their manifest, a 320 px window and a black one.
  dir = path.join(WORK, 'chain');
  fs.rmSync(dir, { recursive: true, force: true });
  execFileSync(chainWindowsTool(), [dir, '120'], { stdio: 'ignore' });
  windows = [0, 1, 2].map((w) => path.join(dir, `w${w}.mp4`));
});
after(async () => {
  await env?.browser.close();
  await env?.server.close();
});

/** The viewer's chained track and what it shows, once its frames (which
 * follow the track) have all come. */
const shown = (page) => page.evaluate(async () => {
  const v = document.querySelector('proxypose-viewer');
  await v.framesShown;
  return {
    track: v.track,
    windows: v.windowTracks?.length ?? 0,
    frames: v.frames.map((f) => f.length),
    jobs: v.jobs.map((j) => j.name),
    // Frames 48 (the overlap, shown once) and 49 come from windows 0 and 1.
    at48: (({ window, frame }) => ({ window, frame }))(v._source(48)),
    at49: (({ window, frame }) => ({ window, frame }))(v._source(49)),
  };
});

/** The page's chained track against the command line's file: the same
 * poses, statuses and flags, each frame's window and overlap, the chain
 * block, and the JSON download byte for byte. */
async function assertSameChain(page, got, file, what) {
  const native = JSON.parse(fs.readFileSync(file, 'utf8'));
  const { maxDiff, mismatches } = compareTracks(got.track, native);
  console.log(`# chain (${what}): page vs proxypose chain, largest pose difference ${maxDiff.toExponential(2)}`);
  assert.equal(maxDiff, 0, `${what}: chained poses differ by ${maxDiff}`);
  assert.deepEqual(mismatches, [], `${what}: frames whose status, faces or flag differ`);
  assert.deepEqual(got.track.frames.map((f) => [f.window, f.overlap]), native.frames.map((f) => [f.window, f.overlap]));
  assert.deepEqual(got.track.chain, native.chain);
  const json = await page.evaluate(() => document.querySelector('proxypose-viewer').trackFile('json'));
  assert.equal(json, fs.readFileSync(file, 'utf8'), `${what}: the JSON download is not the command line's file`);
}

test('the page chains window proxies as `proxypose chain` does, in order and with their manifest', async () => {
  const cli = cliTool();
  const ordered = path.join(dir, 'chained-order.json');
  execFileSync(cli, ['chain', ...windows, '--fov-deg', '45', '--out', ordered], { stdio: 'ignore' });
  const noSmooth = path.join(dir, 'chained-no-smooth.json');
  execFileSync(cli, ['chain', ...windows, '--fov-deg', '45', '--no-smooth', '--out', noSmooth], { stdio: 'ignore' });
  const withManifest = path.join(dir, 'chained-manifest.json');
  execFileSync(cli, ['chain', '--windows', path.join(dir, 'windows.json'), '--out', withManifest], { stdio: 'ignore' });

  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(`${env.url}/index.html?no-sw`);
    // In the order dropped: each window's query found in its frame 1, the
    // settings' 45° camera.
    await page.check('#chain-windows');
    await page.setInputFiles('#proxy-input', windows);
    await waitTrack(page);
    const a = await shown(page);
    assert.equal(a.track.frames.length, 120);
    assert.equal(a.windows, 3);
    assert.deepEqual(a.frames, [49, 49, 24]);
    assert.deepEqual(a.at48, { window: 0, frame: 48 });
    assert.deepEqual(a.at49, { window: 1, frame: 1 });
    await assertSameChain(page, a, ordered, 'in order');
    const summary = await page.evaluate(() => document.querySelector('proxypose-viewer').shadowRoot.querySelector('.summary').textContent);
    assert.match(summary, /chain: 3 windows \(1–49, 49–97, 97–120\)/);
    // The 3D view marks the same window boundaries as the plots.
    const marks = await page.evaluate(async () => {
      const v = document.querySelector('proxypose-viewer');
      const view = await v.view3dPromise;
      return view ? Array.from(view.boundaries) : null;
    });
    assert.deepEqual(marks, [48, 96], 'the 3D view does not have the window boundaries');
    // Smoothing off re-chains without the pass over the whole track, each
    // window still smoothed: `proxypose chain --no-smooth`.
    await page.evaluate(() => {
      const v = document.querySelector('proxypose-viewer');
      v.shadowRoot.querySelector('.settings').elements.smooth.checked = false;
      return v.apply();
    });
    const raw = await shown(page);
    assert.equal(raw.track.smoothed, false);
    await assertSameChain(page, raw, noSmooth, 'in order, --no-smooth');
    await page.evaluate(() => document.querySelector('proxypose-viewer').seek(60));
    fs.mkdirSync(OUT, { recursive: true });
    await page.screenshot({ path: path.join(OUT, 'chain.png'), fullPage: true });

    // With the manifest, the files dropped in any order: the manifest's
    // order, cameras and queries, the track in its source camera.
    await page.goto(`${env.url}/index.html?no-sw`);
    await page.setInputFiles('#proxy-input', [windows[2], path.join(dir, 'windows.json'), windows[0], windows[1]]);
    await waitTrack(page);
    const b = await shown(page);
    assert.deepEqual(b.jobs, ['w0.mp4', 'w1.mp4', 'w2.mp4']);
    assert.equal(b.windows, 3);
    await assertSameChain(page, b, withManifest, 'with the manifest');
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('bad windows: another size, no cube, a missing proxy, another camera: one message, nothing shown', async () => {
  const wide = path.join(dir, 'wide');
  fs.mkdirSync(wide, { recursive: true });
  const m = JSON.parse(fs.readFileSync(path.join(dir, 'windows.json'), 'utf8'));
  m.windows[1].camera.fx *= 1.1;
  const wideManifest = path.join(wide, 'windows.json');
  fs.writeFileSync(wideManifest, JSON.stringify(m));
  const cases = [
    { chain: true, files: [windows[0], path.join(dir, 'big.mp4')], needle: /big\.mp4: 320x320, but the first window w0\.mp4 is 256x256/ },
    { chain: true, files: [windows[0], path.join(dir, 'black.mp4')], needle: /black\.mp4: no cube face found in frame 1/ },
    { chain: false, files: [path.join(dir, 'windows.json'), windows[0]], needle: /windows\.json: window 1's proxy w1\.mp4 is not among the dropped files/ },
    { chain: false, files: [wideManifest, ...windows], needle: /windows\.json: window 1: its camera .* differs from window 0's/ },
  ];
  const { context, page } = await newPage(env.browser);
  try {
    for (const c of cases) {
      await page.goto(`${env.url}/index.html?no-sw`);
      if (c.chain) await page.check('#chain-windows');
      await page.setInputFiles('#proxy-input', c.files);
      await page.waitForFunction(() => document.getElementById('message').classList.contains('error'), null, { timeout: 60000 });
      const msg = await page.locator('#message').textContent();
      assert.match(msg, c.needle);
      const v = await page.evaluate(() => {
        const el = document.querySelector('proxypose-viewer');
        return { track: el.track, tracks: el.tracks.length, frames: el.frames.length, state: el.state };
      });
      assert.deepEqual(v, { track: null, tracks: 0, frames: 0, state: 'error' }, `${msg}: something is shown`);
    }
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});
