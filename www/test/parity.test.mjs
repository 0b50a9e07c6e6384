// One solver behind every shell: the page (index.html?src=…, decoding in the
// browser) and the command line (`proxypose track`, decoding with FFmpeg)
// must give the same track of the same proxy video. Every generated case
// (tests/cases.rs: clean, blurred, noisy, colour drift, fast, slow, far,
// one- and two-face endings, off-centre queries, other sizes) is tracked both
// ways and compared frame by frame: on every frame of every video the two
// rotations agree within ROT_BOUND_DEG, the translations within
// TRANS_BOUND_MM, and status, face count and suspect flag are equal. Each
// track is also scored against the ground truth (`proxypose eval`).
// The table is printed as '#' lines and written to
// test-output/parity.json.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { execFile } from 'node:child_process';
import { promisify } from 'node:util';
import { start, newPage, waitTrack, generatedCases, generatorVersion, cliTool, OUT, WORK } from './helpers.mjs';

const ROT_BOUND_DEG = 0.05;
const TRANS_BOUND_MM = 0.1;
const run = promisify(execFile);

let env;
before(async () => {
  env = await start();
});
after(async () => {
  await env?.browser.close();
  await env?.server.close();
});

/** Angle between two rotations, degrees: ‖A − B‖_F = 2√2 sin(θ/2), which
 * keeps its precision for tiny angles (acos of the trace does not). */
function rotDiffDeg(a, b) {
  let s = 0;
  for (let r = 0; r < 3; r++) for (let c = 0; c < 3; c++) s += (a[r][c] - b[r][c]) ** 2;
  return (2 * Math.asin(Math.min(1, Math.sqrt(s) / (2 * Math.SQRT2))) * 180) / Math.PI;
}

/** Frame-by-frame differences of two tracks of one video. */
function compare(page, cli) {
  const n = Math.min(page.frames.length, cli.frames.length);
  let rot = 0;
  let trans = 0;
  let rotAt = -1;
  let transAt = -1;
  const flags = [];
  let inexact = 0;
  let over = 0;
  let first = -1;
  for (let i = 0; i < n; i++) {
    const [p, c] = [page.frames[i], cli.frames[i]];
    const r = rotDiffDeg(p.R, c.R);
    const same = (a, b) => a.length === b.length && a.every((x, j) => x === b[j]);
    if (!same(p.R.flat(), c.R.flat()) || !same(p.t, c.t)) inexact++;
    const t = Math.hypot(...p.t.map((x, j) => x - c.t[j])) * 1000;
    if (r > rot) [rot, rotAt] = [r, i];
    if (t > trans) [trans, transAt] = [t, i];
    if (r > ROT_BOUND_DEG || t > TRANS_BOUND_MM) {
      over++;
      if (first < 0) first = i;
    }
    if (p.status !== c.status || p.faces !== c.faces || p.suspect !== c.suspect) {
      flags.push(`${i}: page ${p.status}/${p.faces}${p.suspect ? '/suspect' : ''} cli ${c.status}/${c.faces}${c.suspect ? '/suspect' : ''}`);
    }
  }
  return { frames: n, pageFrames: page.frames.length, cliFrames: cli.frames.length, rot, rotAt, trans, transAt, over, first, flags, inexact };
}

const pad = (x, n) => String(x).padStart(n);
const padEnd = (x, n) => String(x).padEnd(n);

test('page and command line give the same track of every generated proxy', async (t) => {
  const t0 = performance.now();
  const cases = generatedCases();
  const tGen = performance.now() - t0;
  const cli = cliTool();
  const work = path.join(WORK, 'parity');
  fs.mkdirSync(work, { recursive: true });
  console.log(`# parity: ${cases.length} generated proxies (${generatorVersion()}), made or found in ${(tGen / 1000).toFixed(1)} s; ` +
    `bounds ${ROT_BOUND_DEG} deg, ${TRANS_BOUND_MM} mm on every frame`);
  const eval_ = async (pred, gtFile) => JSON.parse((await run(cli, ['eval', '--pred', pred, '--gt', gtFile, '--json'], { maxBuffer: 1 << 26 })).stdout);
  const rows = [];
  const { context, page } = await newPage(env.browser);
  try {
    for (const c of cases) {
      const q = c.gt.query.join(',');
      const gtFile = path.join(path.dirname(c.video), 'gt.json');
      const pageFile = path.join(work, `${c.name}-page.json`);
      const cliFile = path.join(work, `${c.name}-cli.json`);
      // The command line runs while the page solves.
      const cliDone = run(cli, ['track', c.video, '--query', q, '--fov-deg', '45', '--out', cliFile], { maxBuffer: 1 << 26 });
      const p0 = performance.now();
      await page.goto(`${env.url}/index.html?src=${c.url}&query=${q}&fov-deg=45&no-sw`);
      const { track } = await waitTrack(page);
      const pageMs = performance.now() - p0;
      fs.writeFileSync(pageFile, JSON.stringify(track));
      await cliDone;
      const cliTrack = JSON.parse(fs.readFileSync(cliFile, 'utf8'));
      const [mPage, mCli] = await Promise.all([eval_(pageFile, gtFile), eval_(cliFile, gtFile)]);
      rows.push({
        name: c.name,
        kind: c.spec.kind,
        size: `${c.gt.intrinsics.width}x${c.gt.intrinsics.height}`,
        ...compare(track, cliTrack),
        pageAre: mPage.are_deg,
        cliAre: mCli.are_deg,
        pageAte: mPage.ate_mm,
        cliAte: mCli.ate_mm,
        pageMs,
        errors: [...page.errors],
      });
      page.errors.length = 0;
    }
  } finally {
    await context.close();
  }

  const total = (performance.now() - t0) / 1000;
  console.log('# parity: page (browser decode) vs CLI (FFmpeg decode), per video: largest differences and their frames, frames over a ' +
    'bound and the first of them, frames whose status/faces/suspect differ, frames not bit-identical; ARE/ATE of each track against the ground truth');
  console.log(`# ${padEnd('case', 18)} ${padEnd('size', 7)} frames  max rot°  @fr  max mm  @fr  >bound  first  flags  !bits  ` +
    'ARE° page   ARE° cli  ATE mm page  ATE mm cli');
  for (const r of rows) {
    console.log(`# ${padEnd(r.name, 18)} ${padEnd(r.size, 7)} ${pad(r.frames, 6)} ${pad(r.rot.toFixed(4), 9)} ${pad(r.rotAt, 4)} ` +
      `${pad(r.trans.toFixed(3), 7)} ${pad(r.transAt, 4)} ${pad(r.over, 7)} ${pad(r.first, 6)} ${pad(r.flags.length, 6)} ${pad(r.inexact, 6)} ` +
      `${pad(r.pageAre.toFixed(3), 10)} ${pad(r.cliAre.toFixed(3), 10)} ${pad(r.pageAte.toFixed(2), 12)} ${pad(r.cliAte.toFixed(2), 11)}`);
  }
  const failing = rows.filter((r) => r.rot > ROT_BOUND_DEG || r.trans > TRANS_BOUND_MM || r.flags.length || r.inexact || r.pageFrames !== r.cliFrames);
  const mean = (k) => rows.reduce((a, r) => a + r[k], 0) / rows.length;
  console.log(`# parity: ${rows.length - failing.length} of ${rows.length} videos agree bit for bit on every frame; ` +
    `mean ARE page ${mean('pageAre').toFixed(3)} deg, cli ${mean('cliAre').toFixed(3)} deg; ` +
    `page ${(mean('pageMs') / 1000).toFixed(2)} s a video; ${total.toFixed(0)} s in all`);
  fs.mkdirSync(OUT, { recursive: true });
  fs.writeFileSync(path.join(OUT, 'parity.json'), JSON.stringify({ bounds: { rot_deg: ROT_BOUND_DEG, trans_mm: TRANS_BOUND_MM }, rows }, null, 1));

  // One subtest per video, so that a failure names the video.
  for (const r of rows) {
    await t.test(`${r.name} (${r.kind})`, () => {
      assert.deepEqual(r.errors, [], 'page errors');
      assert.equal(r.pageFrames, r.cliFrames, 'frame count');
      assert.ok(r.rot <= ROT_BOUND_DEG, `rotations differ by ${r.rot.toFixed(4)} deg at frame ${r.rotAt} (${r.over} frames over a bound)`);
      assert.ok(r.trans <= TRANS_BOUND_MM, `translations differ by ${r.trans.toFixed(3)} mm at frame ${r.transAt}`);
      assert.deepEqual(r.flags, [], 'status/faces/suspect differ');
      // WebCodecs and FFmpeg give these videos byte-identical planes
      // (decoders.test.mjs), and the solver gives the same bits on wasm32
      // and natively (src/math.rs), so the poses are the same bits.
      assert.equal(r.inexact, 0, `${r.inexact} frames whose poses are not bit for bit the command line's`);
    });
  }
});

test('the solver built without SIMD (the fallback where a browser lacks it) gives the same bits', async () => {
  // A few cases of different kinds: the fallback is the same code compiled
  // without vector instructions, so any one that diverges shows.
  const cases = generatedCases().filter((c, i, all) => all.findIndex((d) => d.spec.kind === c.spec.kind) === i).slice(0, 4);
  const { context, page } = await newPage(env.browser);
  try {
    for (const c of cases) {
      const q = c.gt.query.join(',');
      const solved = {};
      for (const flag of ['', '&no-simd']) {
        await page.goto(`${env.url}/index.html?src=${c.url}&query=${q}&fov-deg=45&no-sw${flag}`);
        const { track } = await waitTrack(page);
        const simd = await page.evaluate(() => document.querySelector('proxypose-viewer').info.simd);
        solved[flag ? 'fallback' : 'simd'] = { track, simd };
      }
      assert.equal(solved.simd.simd, true, 'Chromium runs SIMD wasm: the page should load the SIMD module');
      assert.equal(solved.fallback.simd, false, 'no-simd should load the module without SIMD');
      const d = compare(solved.fallback.track, solved.simd.track);
      console.log(`# ${c.name}: fallback vs SIMD module, ${d.frames} frames, ${d.inexact} not bit-identical`);
      assert.equal(d.pageFrames, d.cliFrames, `${c.name}: frame count`);
      assert.deepEqual(d.flags, [], `${c.name}: status/faces/suspect differ`);
      assert.equal(d.inexact, 0, `${c.name}: ${d.inexact} frames whose poses differ between the modules`);
    }
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});
