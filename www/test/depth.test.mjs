// Browser test of a metric track on the page (issue 19): a track made metric
// by a depth map (`proxypose track --depth`, "units": "m") is shown in
// metres and millimetres with the file's own numbers, re-solving it (which
// would make a unitless track: the page applies no depth map) is refused
// with a message, and the unitless track of the same proxy is shown as
// before. A proxy dropped with its depth .npz is made metric in the page by
// the solver's applyDepth: the page's files are the command line's. The
// depth file is written here: a plane through the true cube
// centre at twice its scene depth, so the track's scale is about 2 m per
// scene unit.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import zlib from 'node:zlib';
import { start, newPage, cases, cliBinary, waitTrack, WORK } from './helpers.mjs';

const SCALE = 2;

let env;
before(async () => {
  env = await start();
});
after(async () => {
  await env?.browser.close();
  await env?.server.close();
});

const CASE = (() => {
  const all = cases();
  return all.find((x) => x.name.startsWith('clean')) ?? all[0];
})();
const DIR = path.join(WORK, 'depth');
fs.mkdirSync(DIR, { recursive: true });
fs.copyFileSync(CASE.video, path.join(DIR, 'proxy.mp4'));

/** CRC-32 (the zip one), which the npz reader checks. */
function crc32(buf) {
  let c = ~0;
  for (const b of buf) {
    c ^= b;
    for (let k = 0; k < 8; k++) c = (c >>> 1) ^ (0xedb88320 & -(c & 1));
  }
  return ~c >>> 0;
}

/** An .npy file of little-endian float32 `data` of `shape` (format 1.0). */
function npy(data, shape) {
  let header = `{'descr': '<f4', 'fortran_order': False, 'shape': (${shape.join(', ')}), }`;
  // Magic, version and length take 10 bytes; the header ends in a newline
  // and pads the data to 64 bytes, as numpy writes it.
  header += ' '.repeat(63 - ((10 + header.length) % 64)) + '\n';
  const head = Buffer.alloc(10);
  head.write('\x93NUMPY', 0, 'latin1');
  head[6] = 1;
  head[7] = 0;
  head.writeUInt16LE(header.length, 8);
  const body = Buffer.from(Float32Array.from(data).buffer);
  return Buffer.concat([head, Buffer.from(header, 'latin1'), body]);
}

/** A zip of `files` ({name: Buffer}), stored or (`deflate`) deflated, as
 * numpy's savez and savez_compressed write them: an .npz. */
function npz(files, deflate = false) {
  const locals = [];
  const central = [];
  let offset = 0;
  for (let [name, data] of Object.entries(files)) {
    const n = Buffer.from(name);
    const crc = crc32(data);
    const size = data.length;
    if (deflate) data = zlib.deflateRawSync(data);
    const method = deflate ? 8 : 0;
    const local = Buffer.alloc(30);
    local.writeUInt32LE(0x04034b50, 0);
    local.writeUInt16LE(20, 4);
    local.writeUInt16LE(method, 8);
    local.writeUInt32LE(crc, 14);
    local.writeUInt32LE(data.length, 18);
    local.writeUInt32LE(size, 22);
    local.writeUInt16LE(n.length, 26);
    const dir = Buffer.alloc(46);
    dir.writeUInt32LE(0x02014b50, 0);
    dir.writeUInt16LE(20, 4);
    dir.writeUInt16LE(20, 6);
    dir.writeUInt16LE(method, 10);
    dir.writeUInt32LE(crc, 16);
    dir.writeUInt32LE(data.length, 20);
    dir.writeUInt32LE(size, 24);
    dir.writeUInt16LE(n.length, 28);
    dir.writeUInt32LE(offset, 42);
    locals.push(local, n, data);
    central.push(dir, n);
    offset += local.length + n.length + data.length;
  }
  const cd = Buffer.concat(central);
  const end = Buffer.alloc(22);
  end.writeUInt32LE(0x06054b50, 0);
  end.writeUInt16LE(Object.keys(files).length, 8);
  end.writeUInt16LE(Object.keys(files).length, 10);
  end.writeUInt32LE(cd.length, 12);
  end.writeUInt32LE(offset, 16);
  return Buffer.concat([...locals, cd, end]);
}

// One 32 × 32 map per frame: a map at another size than its video is read
// by the size ratio, as DA3's are.
const M = 32;
const maps = CASE.gt.frames.flatMap((f) => new Array(M * M).fill(f.t[2] * SCALE));
const depthNpy = npy(maps, [CASE.gt.frames.length, M, M]);
fs.writeFileSync(path.join(DIR, 'depth.npz'), npz({ 'depth.npy': depthNpy }));
fs.writeFileSync(path.join(DIR, 'depth-z.npz'), npz({ 'other.npy': npy([1, 2], [2]), 'depth.npy': depthNpy }, true));
const QUERY = CASE.gt.query.join(',');
const proxy = path.join(DIR, 'proxy.mp4');
execFileSync(cliBinary(), ['track', proxy, '--query', QUERY, '--depth', path.join(DIR, 'depth.npz'), '--out', path.join(DIR, 'metric.json')]);
execFileSync(cliBinary(), ['track', proxy, '--query', QUERY, '--out', path.join(DIR, 'unitless.json')]);
const METRIC = JSON.parse(fs.readFileSync(path.join(DIR, 'metric.json'), 'utf8'));
const UNITLESS = JSON.parse(fs.readFileSync(path.join(DIR, 'unitless.json'), 'utf8'));
fs.writeFileSync(path.join(DIR, 'feet.json'), JSON.stringify({ ...UNITLESS, units: 'ft' }));

function writePage(name, body) {
  fs.writeFileSync(path.join(DIR, `${name}.html`), `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">
<script type="module" src="/proxypose-viewer.js"></script></head>
<body>${body}</body></html>`);
  return `${env.url}/work/depth/${name}.html`;
}

/** What a viewer shows: its plot title, summary, frame line and status. */
const shown = (page, sel) => page.evaluate((sel) => {
  const v = document.querySelector(sel);
  const $ = (s) => v.shadowRoot.querySelector(s).textContent;
  return { title: $('.trans-title'), summary: $('.summary'), frame: $('.frame-info'), status: $('.status .msg'), state: v.state };
}, sel);

test('a metric track shows metres and millimetres, its numbers the file\'s; a unitless one as before', async () => {
  assert.equal(METRIC.units, 'm');
  assert.ok(Math.abs(METRIC.depth.scale_m - SCALE) < 0.05 * SCALE, `scale ${METRIC.depth.scale_m}`);
  assert.equal(UNITLESS.units, undefined);
  const { context, page } = await newPage(env.browser);
  const workers = [];
  page.on('worker', (w) => workers.push(w));
  try {
    await page.goto(writePage('both', '<proxypose-viewer id="m" track="metric.json" src="proxy.mp4" layout="proxy"></proxypose-viewer>' +
      '<proxypose-viewer id="u" track="unitless.json" src="proxy.mp4" layout="proxy"></proxypose-viewer>' +
      '<proxypose-viewer id="f" track="feet.json" src="proxy.mp4" layout="proxy"></proxypose-viewer>'));
    await page.waitForFunction(() => ['m', 'u'].every((id) => document.getElementById(id)?.state === 'ready') &&
      document.getElementById('f')?.state === 'error');
    assert.deepEqual(await page.evaluate(() => document.getElementById('m').track), METRIC);

    const m = await shown(page, '#m');
    assert.match(m.title, /^Translation from frame 1 \(m{1,2}, metric\)$/);
    // The plot is in metres only once the cube moved a metre.
    const moved = METRIC.frames.some((f) => f.t.some((x, j) => Math.abs(x - METRIC.frames[0].t[j]) >= 1));
    assert.equal(m.title.includes('(m,'), moved, m.title);
    assert.ok(m.summary.includes(`cube edge ${(1000 * METRIC.cube_edge).toFixed(2)} mm`), m.summary);
    assert.ok(m.summary.includes(`${METRIC.depth.scale_m.toFixed(4)} m per scene unit`), m.summary);
    assert.ok(m.summary.includes(`sampled in ${METRIC.depth.sampled} of ${METRIC.depth.frames} frames, prior on in ${METRIC.depth.used}`), m.summary);
    const tOf = (i) => `t (${METRIC.frames[i].t.map((x) => x.toFixed(4)).join(', ')}) m`;
    assert.ok(m.frame.endsWith(tOf(0)), m.frame);
    const last = METRIC.frames.length - 1;
    await page.evaluate((i) => document.getElementById('m').seek(i), last);
    assert.ok((await shown(page, '#m')).frame.endsWith(tOf(last)));

    const u = await shown(page, '#u');
    assert.equal(u.title, 'Translation from frame 1 (mm)');
    assert.ok(u.summary.includes(`cube edge ${UNITLESS.cube_edge.toFixed(4)}\n`), u.summary);
    assert.ok(!/metric|\bm per\b/.test(u.summary), u.summary);
    assert.ok(!u.frame.includes('t ('), u.frame);

    const f = await shown(page, '#f');
    assert.match(f.status, /feet\.json: not a proxypose\.track\/1 file: "units" is "ft"/);

    // Re-solving the metric track is refused and leaves it shown, with no
    // solver loaded; the unitless one is untouched.
    await page.locator('#m .c-resolve').click();
    const after = await shown(page, '#m');
    assert.match(after.status, /metric\.json is in metres \(made with a depth map\); re-solving here would make a unitless track/);
    assert.equal(after.state, 'ready');
    assert.deepEqual(await page.evaluate(() => document.getElementById('m').track), METRIC);
    assert.equal(workers.length, 0, 'no worker started');
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

const EXT = ['json', 'csv', 'tum'];
const NUMBER = /-?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?/g;

/** `proxypose track --depth FILE` of the proxy (the query found in frame
 * 1, as a dropped proxy has none given): its JSON, CSV and TUM texts. */
function cliDrop(file, tag) {
  const out = (ext) => path.join(DIR, `cli-${tag}.${ext}`);
  execFileSync(cliBinary(), ['track', proxy, '--depth', path.join(DIR, file), '--out', out('json'), '--csv', out('csv'), '--tum', out('tum')]);
  return Object.fromEntries(EXT.map((ext) => [ext, fs.readFileSync(out(ext), 'utf8')]));
}

/** The page viewer's three track files. */
const pageFiles = (page) => page.evaluate(async () => {
  const v = document.querySelector('proxypose-viewer');
  return { json: await v.trackFile('json'), csv: await v.trackFile('csv'), tum: await v.trackFile('tum') };
});

/** The page's files are the command line's: the same text and numbers. */
function checkFiles(got, cli, what) {
  const numbers = (t) => (t.match(NUMBER) ?? []).map(Number);
  for (const ext of EXT) {
    const [a, b] = [numbers(got[ext]), numbers(cli[ext])];
    assert.equal(a.length, b.length, `${what} ${ext}: another file`);
    const diff = Math.max(0, ...a.map((x, i) => Math.abs(x - b[i])));
    console.log(`# ${what} vs command line, ${ext}: max |Δ| ${diff.toExponential(2)}${got[ext] === cli[ext] ? ', byte-identical' : ''}`);
    assert.equal(got[ext].replace(NUMBER, '#'), cli[ext].replace(NUMBER, '#'), `${what} ${ext}: the texts differ in more than numbers`);
    assert.ok(diff <= 1e-6, `${what} ${ext}: numbers differ by ${diff}`);
  }
}

test('a proxy dropped with its depth .npz gives the metric track proxypose track --depth writes', async () => {
  const cli = cliDrop('depth-z.npz', 'drop');
  assert.equal(JSON.parse(cli.json).units, 'm');
  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(`${env.url}/index.html?no-sw`);
    await page.setInputFiles('#proxy-input', [proxy, path.join(DIR, 'depth-z.npz')]);
    const { track } = await waitTrack(page);
    assert.equal(track.units, 'm');
    const files = () => pageFiles(page);
    const check = (got, what) => checkFiles(got, cli, what);
    check(await files(), 'page');
    const m = await shown(page, 'proxypose-viewer');
    assert.match(m.title, /, metric\)$/);
    // Applying unchanged settings re-smooths, and the map is applied again:
    // the track stays metric and the same.
    const again = page.evaluate(() => new Promise((r) => document.querySelector('proxypose-viewer').addEventListener('track', (e) => r(e.detail), { once: true })));
    await page.evaluate(() => document.querySelector('proxypose-viewer').apply());
    assert.equal((await again).units, 'm');
    check(await files(), 're-smoothed page');
    // A depth file without a proxy, or with two, is refused before solving.
    await page.setInputFiles('#proxy-input', [path.join(DIR, 'depth-z.npz')]);
    assert.match(await page.locator('#message').textContent(), /depth-z\.npz: drop one depth \.npz with the one proxy video it is of/);
    // Files that are not depth maps of the proxy are reported by name: what
    // the page unpacks, and what the solver checks.
    const M1 = CASE.gt.frames.length - 1;
    fs.writeFileSync(path.join(DIR, 'no-depth.npz'), npz({ 'other.npy': npy([1, 2], [2]) }));
    fs.writeFileSync(path.join(DIR, 'short.npz'), npz({ 'depth.npy': npy(maps.slice(0, M1 * M * M), [M1, M, M]) }));
    fs.writeFileSync(path.join(DIR, 'not.npz'), 'not a zip');
    for (const [file, why] of [['no-depth.npz', /no-depth\.npz: no "depth" array/], ['short.npz', /short\.npz: .*depth maps/],
      ['not.npz', /not\.npz: not an \.npz file/]]) {
      await page.setInputFiles('#proxy-input', []);
      await page.setInputFiles('#proxy-input', [proxy, path.join(DIR, file)]);
      await page.waitForFunction(() => document.querySelector('proxypose-viewer').state === 'error');
      assert.match(await page.locator('#message').textContent(), why);
    }
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('a depth .npz with intrinsics sets the camera, as proxypose track --depth takes it', async () => {
  // Intrinsics in map pixels (32 × 32 for the 512 × 512 proxy, × 16):
  // focal lengths of mean 40 (640 px), frame 0's principal point at
  // (259.2, 252.8) px.
  const k = (fx, cx, cy) => [fx, 0, cx, 0, fx, cy, 0, 0, 1];
  const n = CASE.gt.frames.length;
  const ks = CASE.gt.frames.flatMap((_, i) => (i === 0 ? k(39, 16.2, 15.8) : k((40 * n - 39) / (n - 1), 16, 16)));
  fs.writeFileSync(path.join(DIR, 'depth-k.npz'), npz({ 'depth.npy': depthNpy, 'intrinsics.npy': npy(ks, [n, 3, 3]) }));
  const cli = cliDrop('depth-k.npz', 'k');
  const doc = JSON.parse(cli.json);
  // The mean focal length over frames, frame 0's principal point.
  assert.ok(Math.abs(doc.intrinsics.fx - 16 * 40) < 1e-3, JSON.stringify(doc.intrinsics));
  assert.ok(Math.abs(doc.intrinsics.cx - 259.2) < 1e-3 && Math.abs(doc.intrinsics.cy - 252.8) < 1e-3, JSON.stringify(doc.intrinsics));
  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(`${env.url}/index.html?no-sw`);
    await page.setInputFiles('#proxy-input', [proxy, path.join(DIR, 'depth-k.npz')]);
    const { track } = await waitTrack(page);
    assert.equal(track.intrinsics.fx, doc.intrinsics.fx);
    checkFiles(await pageFiles(page), cli, 'page, map camera');
    // The form shows the map's camera, so applying the settings keeps it.
    const again = page.evaluate(() => new Promise((r) => document.querySelector('proxypose-viewer').addEventListener('track', (e) => r(e.detail), { once: true })));
    await page.evaluate(() => document.querySelector('proxypose-viewer').apply());
    assert.equal((await again).intrinsics.fx, doc.intrinsics.fx);
    checkFiles(await pageFiles(page), cli, 're-applied page, map camera');
    // The next proxy dropped without a map is solved in the camera the form
    // had before the map's.
    const next = page.evaluate(() => new Promise((r) => document.querySelector('proxypose-viewer').addEventListener('track', (e) => r(e.detail), { once: true })));
    await page.setInputFiles('#proxy-input', []);
    await page.setInputFiles('#proxy-input', [proxy]);
    assert.equal((await next).intrinsics.fx, UNITLESS.intrinsics.fx);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});
