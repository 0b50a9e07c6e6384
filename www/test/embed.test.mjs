// Browser tests of <proxypose-viewer> on a project page (issue 18): a
// precomputed track shown without the solver, many elements sharing one
// worker and solving only once scrolled into view, and the source video with
// the pose drawn at the tracked point. The pages are written into the test
// server's /work/embed/ folder, with the proxy of a sample (or generated)
// case and its track as `proxypose track` writes it.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { start, newPage, cases, cliBinary, compareTracks, hasFfmpeg, OUT, WORK, DIST } from './helpers.mjs';
import { serve } from './server.mjs';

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
const DIR = path.join(WORK, 'embed');
fs.mkdirSync(DIR, { recursive: true });
fs.copyFileSync(CASE.video, path.join(DIR, 'proxy.mp4'));
const QUERY = CASE.gt.query.join(',');
execFileSync(cliBinary(), ['track', path.join(DIR, 'proxy.mp4'), '--query', QUERY, '--out', path.join(DIR, 'track.json')]);
const TRACK = JSON.parse(fs.readFileSync(path.join(DIR, 'track.json'), 'utf8'));

let SOURCE = null;
/** A rendered source video and its track in the source's camera (made once). */
function renderedSource() {
  if (SOURCE) return SOURCE;
  // A rendered source: the proxy, dimmed (so that nothing in it is as white
  // as the overlay's origin dot), inside a larger 768x576 frame at (128, 32);
  // its track is the proxy's mapped to that camera as `generate --track`
  // maps a track through the crop (here a shift by the offset).
  const [W, H, X0, Y0] = [768, 576, 128, 32];
  const source = path.join(DIR, 'source.mp4');
  execFileSync('ffmpeg', ['-v', 'error', '-y', '-i', path.join(DIR, 'proxy.mp4'), '-vf',
    `colorchannelmixer=rr=.45:gg=.45:bb=.45,pad=${W}:${H}:${X0}:${Y0}:color=0x202020`, '-c:v', 'libx264', '-pix_fmt', 'yuv420p', '-crf', '18', source]);
  const st = structuredClone(TRACK);
  Object.assign(st.intrinsics, { cx: TRACK.intrinsics.cx + X0, cy: TRACK.intrinsics.cy + Y0, width: W, height: H });
  st.query = [TRACK.query[0] + X0, TRACK.query[1] + Y0];
  for (const f of st.frames) for (const q of f.corners) q.corners = q.corners.map(([u, v]) => [u + X0, v + Y0]);
  delete st.settings;
  fs.writeFileSync(path.join(DIR, 'source-track.json'), JSON.stringify(st));
  SOURCE = { W, H, st, source };
  return SOURCE;
}

let CROPPED = null;
/** A source the proxy is a released crop of, and the proxy's track in that
 * source's camera as the command line writes it (`track --points`, the
 * tracking of `generate --points --track`), made once: the proxy, dimmed,
 * at (X0, 0) of a 768x512 frame, so that the released square crop around
 * the source query (the proxy's query shifted by X0) is the proxy itself
 * (512 px, no resize). */
function croppedSource() {
  if (CROPPED) return CROPPED;
  const [W, H] = [768, 512];
  const [qu, qv] = CASE.gt.query;
  // The released crop starts at clip(u - 256, 0, 256): at 0 for a query
  // left of the proxy's centre column, else at 256.
  const X0 = qu >= 256 ? 256 : 0;
  const query = [qu + X0, qv];
  const source = path.join(DIR, 'source-crop.mp4');
  execFileSync('ffmpeg', ['-v', 'error', '-y', '-i', path.join(DIR, 'proxy.mp4'), '-vf',
    `colorchannelmixer=rr=.45:gg=.45:bb=.45,pad=${W}:${H}:${X0}:0:color=0x202020`, '-c:v', 'libx264', '-pix_fmt', 'yuv420p', '-crf', '18', source]);
  const proxies = path.join(DIR, 'crop-proxies');
  fs.rmSync(proxies, { recursive: true, force: true });
  fs.mkdirSync(proxies);
  fs.copyFileSync(path.join(DIR, 'proxy.mp4'), path.join(proxies, 'group_0-0.mp4'));
  const points = path.join(DIR, 'crop-points.json');
  fs.writeFileSync(points, JSON.stringify({ video_path: 'source-crop.mp4', frame_index: 0, groups: { group_0: [query] } }));
  const tracks = path.join(DIR, 'crop-tracks');
  fs.rmSync(tracks, { recursive: true, force: true });
  execFileSync(cliBinary(), ['track', proxies, '--points', points, '--out', tracks], { stdio: 'ignore' });
  const st = JSON.parse(fs.readFileSync(path.join(tracks, 'group_0-0.json'), 'utf8'));
  CROPPED = { W, H, X0, query, source, points, st, track: 'crop-tracks/group_0-0.json' };
  return CROPPED;
}

/** The largest difference between two tracks' numbers: camera, query,
 * registration, and every frame's pose and detected corners. */
function trackDiff(a, b) {
  let d = 0;
  const walk = (x, y, where) => {
    if (typeof x === 'number' || typeof y === 'number') {
      if (typeof x !== 'number' || typeof y !== 'number') throw new Error(`${where}: ${x} vs ${y}`);
      d = Math.max(d, Math.abs(x - y));
    } else if (Array.isArray(x) || Array.isArray(y)) {
      assert.equal(x?.length, y?.length, `${where}: lengths`);
      x.forEach((v, i) => walk(v, y[i], `${where}[${i}]`));
    } else if (x && y && typeof x === 'object') {
      for (const k of Object.keys(x)) if (k in y) walk(x[k], y[k], `${where}.${k}`);
    } else {
      assert.equal(x, y, where);
    }
  };
  for (const k of ['intrinsics', 'query', 'cube_edge', 'registration_px', 'silhouette_shift_px', 'frames']) walk(a[k], b[k], k);
  return d;
}

/** Where the overlay's origin dot is on a screenshot of a source panel
 * showing a `W`-wide dimmed source: the centroid of its near-white pixels,
 * in source pixels. */
async function originDot(page, shot, W) {
  const img = await pngPixels(page, shot);
  let [sx, sy, n] = [0, 0, 0];
  for (let y = 0; y < img.height; y++) {
    for (let x = 0; x < img.width; x++) {
      const i = (y * img.width + x) * 4;
      if (Math.min(img.data[i], img.data[i + 1], img.data[i + 2]) > 200) {
        sx += x;
        sy += y;
        n++;
      }
    }
  }
  assert.ok(n > 3, `no origin dot found (${n} white pixels)`);
  // Screenshot pixel centres are at +0.5; source pixels map by the box's scale.
  const scale = img.width / W;
  return { at: [(sx / n + 0.5) / scale - 0.5, (sy / n + 0.5) / scale - 0.5], scale };
}

/** Writes /work/embed/NAME.html: the one script tag and `body`. */
function writePage(name, body, style = '') {
  fs.writeFileSync(path.join(DIR, `${name}.html`), `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">
<script type="module" src="/proxypose-viewer.js"></script>
<style>body { margin: 8px; font: 14px system-ui; } ${style}</style></head>
<body>${body}</body></html>`);
  return `${env.url}/work/embed/${name}.html`;
}

/** The RGBA pixels of a PNG (decoded by the browser): {width, height, data}. */
async function pngPixels(page, png) {
  const r = await page.evaluate(async (b64) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = new OffscreenCanvas(img.naturalWidth, img.naturalHeight);
    const ctx = c.getContext('2d');
    ctx.drawImage(img, 0, 0);
    return { width: c.width, height: c.height, data: Array.from(ctx.getImageData(0, 0, c.width, c.height).data) };
  }, png.toString('base64'));
  return { ...r, data: Uint8Array.from(r.data) };
}

/** Counts the page's requests for .wasm files and the workers it starts. */
function watch(page) {
  const seen = { wasm: [], workers: 0 };
  page.on('request', (r) => {
    if (/\.wasm(\?|$)/.test(r.url())) seen.wasm.push(r.url());
  });
  page.on('worker', () => seen.workers++);
  return seen;
}

test('track= shows a precomputed track without loading the solver; re-solving loads it', async () => {
  const { context, page } = await newPage(env.browser);
  const seen = watch(page);
  try {
    await page.goto(writePage('track', '<proxypose-viewer id="v" track="track.json" src="proxy.mp4" layout="proxy"></proxypose-viewer>'));
    await page.waitForFunction(() => document.getElementById('v')?.state === 'ready');
    const before = await page.evaluate(() => document.querySelector('#v').shadowRoot.querySelector('.v-proxy .frame').getBoundingClientRect().height);
    await page.waitForFunction(() => document.querySelector('#v').shadowRoot.querySelector('.vid-proxy').readyState >= 2, null, { timeout: 30000 });
    const r = await page.evaluate(() => {
      const v = document.getElementById('v');
      const frame = v.shadowRoot.querySelector('.v-proxy .frame').getBoundingClientRect();
      return { track: v.track, height: frame.height, width: frame.width };
    });
    assert.deepEqual(r.track, TRACK, '.track is the file');
    assert.ok(Math.abs(r.height - before) < 0.5 && Math.abs(r.width - r.height) < 0.5, `layout shift: ${before} -> ${r.height}`);
    // Keyboard: the play button starts the video.
    await page.locator('#v .c-play').focus();
    await page.keyboard.press('Enter');
    await page.waitForFunction(() => !document.querySelector('#v').shadowRoot.querySelector('.vid-proxy').paused);
    assert.equal(await page.locator('#v .c-play').getAttribute('aria-label'), 'Pause');
    await page.waitForTimeout(500);
    assert.deepEqual(seen.wasm, [], 'no .wasm file requested');
    assert.equal(seen.workers, 0, 'no worker started');
    fs.mkdirSync(OUT, { recursive: true });
    await page.screenshot({ path: path.join(OUT, 'embed-track.png') });

    // The reader asks to re-solve: now the solver loads and solves the proxy
    // with the track's own camera and query, which gives the same track.
    const solved = page.evaluate(() => new Promise((resolve) => document.getElementById('v').addEventListener('track', (e) => resolve(e.detail), { once: true })));
    await page.locator('#v .c-resolve').click();
    const again = await solved;
    assert.ok(seen.wasm.some((u) => u.endsWith('proxypose_solver_bg.wasm')), 'the solver loads on re-solve');
    assert.equal(seen.workers, 1);
    const d = compareTracks(again, TRACK);
    assert.ok(d.maxDiff < 1e-6, `re-solved track differs by ${d.maxDiff}`);
    assert.deepEqual(d.mismatches, []);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('eight elements, four below the fold: only the visible ones solve until scrolled, one worker, off-screen ones pause', async () => {
  const el = `<proxypose-viewer src="proxy.mp4" query="${QUERY}" fov-deg="45" layout="proxy" autoplay muted loop></proxypose-viewer>`;
  const row = `<div class="row">${el.repeat(4)}</div>`;
  const url = writePage('many', `${row}<div class="spacer"></div>${row}`,
    '.row { display: grid; grid-template-columns: repeat(4, minmax(0, 1fr)); gap: 8px; } .spacer { height: 3000px; }');
  const { context, page } = await newPage(env.browser);
  const seen = watch(page);
  try {
    await page.goto(url);
    const states = () => page.evaluate(() => [...document.querySelectorAll('proxypose-viewer')].map((v) => ({
      state: v.state, track: !!v.track, playing: !v.shadowRoot.querySelector('.vid-proxy').paused,
    })));
    await page.waitForFunction(() => [...document.querySelectorAll('proxypose-viewer')].slice(0, 4).every((v) => v.state === 'ready'), null, { timeout: 60000 });
    await page.waitForTimeout(500);
    let s = await states();
    assert.deepEqual(s.map((x) => x.state), ['ready', 'ready', 'ready', 'ready', 'idle', 'idle', 'idle', 'idle']);
    assert.ok(s.slice(4).every((x) => !x.track && !x.playing), 'below the fold: nothing solved or playing');
    await page.waitForFunction(() => [...document.querySelectorAll('proxypose-viewer')].slice(0, 4).every((v) => !v.shadowRoot.querySelector('.vid-proxy').paused));
    assert.equal(seen.workers, 1);

    await page.evaluate(() => window.scrollTo(0, document.body.scrollHeight));
    await page.waitForFunction(() => [...document.querySelectorAll('proxypose-viewer')].every((v) => v.state === 'ready'), null, { timeout: 60000 });
    await page.waitForFunction(() => [...document.querySelectorAll('proxypose-viewer')].slice(4).every((v) => !v.shadowRoot.querySelector('.vid-proxy').paused));
    s = await states();
    assert.ok(s.slice(0, 4).every((x) => !x.playing), 'scrolled away: paused');
    assert.equal(seen.workers, 1, 'one worker for the page');
    assert.equal(seen.wasm.filter((u) => u.endsWith('proxypose_solver_bg.wasm')).length, 1, 'one solver module');
    // The tracks are the same video's: the same track.
    const tracks = await page.evaluate(() => [...document.querySelectorAll('proxypose-viewer')].map((v) => v.track));
    for (const t of tracks.slice(1)) assert.ok(compareTracks(t, tracks[0]).maxDiff < 1e-9);
    assert.ok(compareTracks(tracks[0], TRACK).maxDiff < 1e-6, 'the page solves as the command line does');
    // Scrolled back, the first row resumes.
    await page.evaluate(() => window.scrollTo(0, 0));
    await page.waitForFunction(() => [...document.querySelectorAll('proxypose-viewer')].slice(0, 4).every((v) => !v.shadowRoot.querySelector('.vid-proxy').paused));
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('source= with layout="both": the axes\' origin lands on the projected tracked point of a rendered source', { skip: !hasFfmpeg() && 'needs ffmpeg' }, async () => {
  const { W, st } = renderedSource();

  const { context, page } = await newPage(env.browser, { viewport: { width: 1500, height: 1000 } });
  const seen = watch(page);
  try {
    await page.goto(writePage('source',
      '<proxypose-viewer id="s" track="source-track.json" src="proxy.mp4" source="source.mp4" layout="both" overlay="axes" style="width: 1380px"></proxypose-viewer>'));
    await page.waitForFunction(() => document.getElementById('s').state === 'ready');
    await page.waitForFunction(() => document.querySelector('#s').shadowRoot.querySelector('.vid-source').readyState >= 2, null, { timeout: 30000 });
    const N = 20;
    await page.locator('#s .c-scrub').fill(String(N));
    await page.waitForFunction((n) => {
      const v = document.getElementById('s');
      const r = v.shadowRoot;
      const s = r.querySelector('.vid-source');
      const p = r.querySelector('.vid-proxy');
      return v.stageFrame === n && !s.seeking && !p.seeking && s.readyState >= 2 && p.readyState >= 2;
    }, N);
    await page.waitForTimeout(300);
    const r = await page.evaluate(() => {
      const root = document.getElementById('s').shadowRoot;
      const box = root.querySelector('.v-source .frame').getBoundingClientRect();
      const pbox = root.querySelector('.v-proxy .frame').getBoundingClientRect();
      return {
        box: { x: box.x, y: box.y, width: box.width, height: box.height }, proxyHeight: pbox.height,
        times: [root.querySelector('.vid-source').currentTime, root.querySelector('.vid-proxy').currentTime],
      };
    });
    const shot = await page.screenshot({ clip: r.box });
    fs.writeFileSync(path.join(OUT, 'embed-source.png'), shot);
    await page.screenshot({ path: path.join(OUT, 'embed-both.png') });

    // The tracked point, projected here (not by the page): frame N's t in
    // the source camera, shifted by the track's registration.
    const f = st.frames[N];
    const k = st.intrinsics;
    const reg = st.registration_px ?? [0, 0];
    const u = k.fx * f.t[0] / f.t[2] + k.cx + reg[0];
    const v = k.fy * f.t[1] / f.t[2] + k.cy + reg[1];
    // The origin dot: the only near-white pixels of the dimmed source.
    const { at: got, scale } = await originDot(page, shot, W);
    const err = Math.hypot(got[0] - u, got[1] - v);
    console.log(`# source overlay: origin at (${got.map((x) => x.toFixed(2)).join(', ')}), projected (${u.toFixed(2)}, ${v.toFixed(2)}): ${err.toFixed(2)} px (display scale ${scale.toFixed(3)})`);
    assert.ok(err <= 2, `origin ${err.toFixed(2)} px from the projected point`);
    // Side by side, equally tall, and in step.
    assert.ok(Math.abs(r.box.height - r.proxyHeight) < 1, `panel heights ${r.box.height} / ${r.proxyHeight}`);
    assert.ok(Math.abs(r.times[0] - r.times[1]) < 1 / 24, `source at ${r.times[0]} s, proxy at ${r.times[1]} s`);
    assert.deepEqual(seen.wasm, []);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('malformed embedding attributes and track files are reported on the element', async () => {
  fs.writeFileSync(path.join(DIR, 'not-a-track.json'), JSON.stringify({ format: 'something/2', frames: [] }));
  fs.writeFileSync(path.join(DIR, 'broken.json'), '{"format": ');
  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(writePage('blank', '<p>attributes</p>'));
    for (const [attrs, needle] of [
      ['layout="sideways" src="proxy.mp4"', /layout="sideways": expected one of proxy, source, both, 3d/],
      ['layout="both" src="proxy.mp4"', /layout="both" needs source=/],
      ['layout="proxy" src="proxy.mp4" overlay="axes,sparkles"', /overlay="axes,sparkles"/],
      ['layout="proxy" src="proxy.mp4" fps="fast"', /fps="fast": expected a positive frame rate/],
      ['source="proxy.mp4" aspect="wide"', /aspect="wide"/],
      ['track="missing.json"', /missing\.json: cannot download it \(HTTP 404\)/],
      ['track="not-a-track.json"', /not-a-track\.json: not a proxypose\.track\/1 file: "format" is "something\/2"/],
      ['track="broken.json"', /broken\.json: not a JSON file/],
    ]) {
      const text = await page.evaluate(async (a) => {
        const holder = document.createElement('div');
        holder.innerHTML = `<proxypose-viewer ${a}></proxypose-viewer>`;
        const v = holder.firstElementChild;
        const failed = new Promise((resolve) => v.addEventListener('solve-error', (e) => resolve(e.detail)));
        document.body.prepend(holder);
        const detail = await Promise.race([failed, new Promise((r) => setTimeout(() => r('no solve-error event'), 10000))]);
        const shown = v.shadowRoot.querySelector('.status .msg.error')?.textContent ?? '';
        holder.remove();
        return `${detail} | ${shown}`;
      }, attrs);
      assert.match(text, needle);
      const [event, shown] = text.split(' | ');
      assert.equal(event, shown, 'the message is shown on the element');
    }
  } finally {
    await context.close();
  }
});

test('the display-only cube (track-math.js cubeEdges) is the solver\'s cube', async () => {
  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(writePage('blank', '<p>cube</p>'));
    const r = await page.evaluate(async (track) => {
      const { cubeEdges } = await import('/track-math.js');
      const solver = await import('/pkg/proxypose_solver.js');
      await solver.default();
      const verts = solver.unitVertices();
      const faces = solver.faces();
      const key = (p) => p.map((x) => x.toFixed(9)).join(',');
      const edge = (a, b) => [key(a), key(b)].sort().join('|');
      const out = [];
      for (const f of [track.frames[0], track.frames.at(-1)]) {
        const X = verts.map((v) => {
          const s = v.map((x) => x * track.cube_edge);
          return [0, 1, 2].map((i) => f.R[i][0] * s[0] + f.R[i][1] * s[1] + f.R[i][2] * s[2] + f.t[i]);
        });
        // The solver's edges, visible where one of their two faces faces the camera.
        const want = new Map();
        for (const face of faces) {
          const n = [0, 1, 2].map((i) => f.R[i][0] * face.normal[0] + f.R[i][1] * face.normal[1] + f.R[i][2] * face.normal[2]);
          const c = X[face.vertices[0]];
          const facing = n[0] * c[0] + n[1] * c[1] + n[2] * c[2] < 0;
          face.vertices.forEach((vi, j) => {
            const k = edge(X[vi], X[face.vertices[(j + 1) % 4]]);
            want.set(k, (want.get(k) ?? false) || facing);
          });
        }
        const got = new Map(cubeEdges(f.R, f.t, track.cube_edge).map((e) => [edge(e.from, e.to), e.visible]));
        out.push({ want: [...want].sort(), got: [...got].sort() });
      }
      return out;
    }, TRACK);
    for (const { want, got } of r) {
      assert.equal(got.length, 12);
      assert.deepEqual(got, want);
    }
  } finally {
    await context.close();
  }
});

/** Waits for element `sel`'s next `track` event (after `act`). */
async function nextTrack(page, sel, act) {
  const solved = page.evaluate((s) => new Promise((resolve, reject) => {
    const v = document.querySelector(s);
    v.addEventListener('track', (e) => resolve(e.detail), { once: true });
    v.addEventListener('solve-error', (e) => reject(new Error(e.detail)), { once: true });
  }), sel);
  await act();
  return solved;
}

test('re-solving a track in the source camera solves the proxy in the recovered proxy camera and maps it back', { skip: !hasFfmpeg() && 'needs ffmpeg' }, async () => {
  const { W, H, st, track } = croppedSource();
  assert.deepEqual([st.intrinsics.width, st.intrinsics.height], [W, H], 'the CLI wrote the track in the source camera');
  const { context, page } = await newPage(env.browser, { viewport: { width: 1500, height: 1000 } });
  const seen = watch(page);
  try {
    await page.goto(writePage('resolve-source',
      `<proxypose-viewer id="r" track="${track}" src="proxy.mp4" source="source-crop.mp4" layout="both" style="width: 1380px"></proxypose-viewer>`));
    await page.waitForFunction(() => document.getElementById('r')?.state === 'ready');
    assert.deepEqual(await page.evaluate(() => document.getElementById('r').track), st);
    assert.deepEqual(seen.wasm, []);
    // Nothing changed: the file's track, in the file's (source) camera.
    const again = await nextTrack(page, '#r', () => page.locator('#r .c-resolve').click());
    assert.deepEqual(again.intrinsics, st.intrinsics);
    assert.deepEqual(again.query, st.query);
    const d = trackDiff(again, st);
    console.log(`# re-solved source-camera track: largest difference from the file ${d.toExponential(2)}`);
    assert.ok(d <= 1e-9, `re-solved track differs from the file by ${d}`);
    assert.deepEqual(compareTracks(again, st).mismatches, []);
    // The form shows the proxy camera it was solved in.
    const form = await page.evaluate(() => {
      const f = document.getElementById('r').shadowRoot.querySelector('.settings').elements;
      return { focal: Number(f.focal_px.value), query: f.query.value };
    });
    assert.ok(Math.abs(form.focal - st.intrinsics.fx) < 1e-9, `form focal ${form.focal}`);
    // A changed setting (stiffer smoothing): another track, still in the source camera.
    const stiff = await nextTrack(page, '#r', () => page.evaluate(() => {
      const v = document.getElementById('r');
      v.shadowRoot.querySelector('.settings').elements.w_t.value = '20000';
      return v.apply();
    }));
    assert.deepEqual(stiff.intrinsics, st.intrinsics);
    const moved = compareTracks(stiff, st).maxDiff;
    assert.ok(moved > 1e-6, `a changed setting moved the poses by only ${moved}`);
    // A source-camera track that no released crop of the proxy explains (the
    // overlay test's, shifted by hand into a larger frame) is refused with
    // the reason, not solved in a wrong camera.
    if (hasFfmpeg()) renderedSource();
    await page.evaluate(() => {
      const holder = document.createElement('div');
      holder.innerHTML = '<proxypose-viewer id="x" track="source-track.json" src="proxy.mp4" layout="proxy"></proxypose-viewer>';
      document.body.append(holder);
    });
    await page.waitForFunction(() => document.getElementById('x')?.state === 'ready');
    const refused = page.evaluate(() => new Promise((resolve) => document.getElementById('x').addEventListener('solve-error', (e) => resolve(e.detail), { once: true })));
    await page.locator('#x .c-resolve').click();
    assert.match(await refused, /proxy\.mp4: cannot re-solve the track in the source camera: .*released crop/);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

test('a proxy-camera track with source-query= is drawn on the source: the axes\' origin lands on the projected tracked point', { skip: !hasFfmpeg() && 'needs ffmpeg' }, async () => {
  const { W, X0, query } = croppedSource();
  const { context, page } = await newPage(env.browser, { viewport: { width: 1500, height: 1000 } });
  const seen = watch(page);
  try {
    await page.goto(writePage('source-query',
      `<proxypose-viewer id="q" track="track.json" src="proxy.mp4" source="source-crop.mp4" source-query="${query.join(',')}" layout="both" overlay="axes" style="width: 1380px"></proxypose-viewer>`));
    await page.waitForFunction(() => document.getElementById('q').state === 'ready');
    await page.waitForFunction(() => document.querySelector('#q').shadowRoot.querySelector('.vid-source').readyState >= 2, null, { timeout: 30000 });
    const N = 20;
    await page.locator('#q .c-scrub').fill(String(N));
    await page.waitForFunction((n) => {
      const v = document.getElementById('q');
      const s = v.shadowRoot.querySelector('.vid-source');
      return v.stageFrame === n && v._other && !s.seeking && s.readyState >= 2;
    }, N);
    await page.waitForTimeout(300);
    const box = await page.evaluate(() => {
      const b = document.getElementById('q').shadowRoot.querySelector('.v-source .frame').getBoundingClientRect();
      return { x: b.x, y: b.y, width: b.width, height: b.height };
    });
    const shot = await page.screenshot({ clip: box });
    fs.writeFileSync(path.join(OUT, 'embed-source-query.png'), shot);
    // .track stays the file (the proxy camera); the projection here is the
    // proxy's camera shifted by the crop (no resize at 512 of 512).
    assert.deepEqual(await page.evaluate(() => document.getElementById('q').track), TRACK);
    const f = TRACK.frames[N];
    const k = TRACK.intrinsics;
    const reg = TRACK.registration_px ?? [0, 0];
    const u = k.fx * f.t[0] / f.t[2] + k.cx + reg[0] + X0;
    const v = k.fy * f.t[1] / f.t[2] + k.cy + reg[1];
    const { at: got } = await originDot(page, shot, W);
    const err = Math.hypot(got[0] - u, got[1] - v);
    console.log(`# source-query overlay: origin at (${got.map((x) => x.toFixed(2)).join(', ')}), projected (${u.toFixed(2)}, ${v.toFixed(2)}): ${err.toFixed(2)} px`);
    assert.ok(err <= 2, `origin ${err.toFixed(2)} px from the projected point`);
    assert.ok(seen.wasm.some((x) => x.endsWith('proxypose_solver_bg.wasm')), 'the solver maps the track');
    // A source query the proxy was not cut around is reported, naming it.
    const msg = await page.evaluate(() => new Promise((resolve) => {
      const holder = document.createElement('div');
      holder.innerHTML = '<proxypose-viewer track="track.json" src="proxy.mp4" source="source-crop.mp4" source-query="5,5" layout="both"></proxypose-viewer>';
      holder.firstElementChild.addEventListener('solve-error', (e) => resolve(e.detail));
      document.body.append(holder);
      setTimeout(() => resolve('no solve-error event'), 20000);
    }));
    assert.match(msg, /source-query="5,5": .*another point/);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});

/** Opens SITE/index.html from a server of that folder alone and waits for
 * every element's track: returns the tracks and what the page requested. */
async function openSite(site, expect) {
  const server = await serve(site);
  const { context, page } = await newPage(env.browser, { viewport: { width: 1280, height: 900 } });
  const seen = watch(page);
  const outside = [];
  const failed = [];
  page.on('request', (r) => {
    if (!r.url().startsWith(server.url) && !r.url().startsWith('data:') && !r.url().startsWith('blob:')) outside.push(r.url());
  });
  page.on('requestfailed', (r) => failed.push(r.url()));
  try {
    await page.goto(`${server.url}/index.html`);
    const n = await page.locator('proxypose-viewer').count();
    assert.equal(n, expect.length);
    // Each element loads its track when connected; scroll through them so
    // that each plays (and draws) once.
    for (let i = 0; i < n; i++) {
      await page.locator('proxypose-viewer').nth(i).scrollIntoViewIfNeeded();
      await page.waitForFunction((k) => document.querySelectorAll('proxypose-viewer')[k].state === 'ready', i, { timeout: 30000 });
    }
    const r = await page.evaluate(() => [...document.querySelectorAll('proxypose-viewer')].map((v) => ({
      track: v.track, layout: v.layout, attrs: Object.fromEntries([...v.attributes].map((a) => [a.name, a.value])),
      msg: v.shadowRoot.querySelector('.status .msg').textContent,
    })));
    await page.screenshot({ path: path.join(OUT, `site-${path.basename(site)}.png`), fullPage: true });
    r.forEach((x, i) => {
      assert.equal(x.layout, expect[i].layout, `${x.attrs.track}: layout`);
      assert.deepEqual(x.track, JSON.parse(fs.readFileSync(path.join(site, x.attrs.track), 'utf8')));
      assert.ok(!/camera but/.test(x.msg), x.msg);
    });
    assert.deepEqual(seen.wasm, [], 'a results page loads no wasm');
    assert.equal(seen.workers, 0);
    assert.deepEqual(outside, [], 'everything comes from the site folder');
    assert.deepEqual(failed, []);
    assert.deepEqual(page.errors, []);
    return r;
  } finally {
    await context.close();
    await server.close();
  }
}

test('proxypose page: the bundled example, and a folder of four results, as static sites', { skip: !hasFfmpeg() && 'needs ffmpeg' }, async () => {
  const cli = cliBinary();
  const demo = path.join(WORK, 'page-demo');
  fs.rmSync(demo, { recursive: true, force: true });
  execFileSync(cli, ['demo', '--out', demo], { stdio: 'ignore' });
  const site1 = path.join(WORK, 'site-demo');
  execFileSync(cli, ['page', demo, '--out', site1, '--viewer', DIST]);
  await openSite(site1, [{ layout: 'proxy' }]);

  // Three results: the proxy and its track; the rendered source of the
  // overlay test with its source-camera track; a second proxy.
  const results = path.join(WORK, 'page-results');
  fs.rmSync(results, { recursive: true, force: true });
  const put = (name, files) => {
    fs.mkdirSync(path.join(results, name), { recursive: true });
    for (const [from, to] of files) fs.copyFileSync(from, path.join(results, name, to));
  };
  put('a-proxy', [[path.join(DIR, 'proxy.mp4'), 'proxy.mp4'], [path.join(DIR, 'track.json'), 'track.json']]);
  const src = renderedSource().source;
  put('b source', [[path.join(DIR, 'proxy.mp4'), 'proxy.mp4'], [src, 'source.mp4'], [path.join(DIR, 'source-track.json'), 'track.json']]);
  const crop = croppedSource();
  put('d points', [[path.join(DIR, 'proxy.mp4'), 'proxy.mp4'], [crop.source, 'source.mp4'], [path.join(DIR, 'track.json'), 'track.json'], [crop.points, 'points.json']]);
  put('c-demo', [[path.join(demo, 'proxy.mp4'), 'proxy.mp4'], [path.join(demo, 'track.json'), 'track.json'], [path.join(demo, 'gt.json'), 'gt.json'], [path.join(demo, 'overlay.mp4'), 'overlay.mp4']]);
  const captions = path.join(WORK, 'captions.json');
  fs.writeFileSync(captions, JSON.stringify({ 'b source': 'The <rendered> source, pose at the tracked point' }));
  const site = path.join(WORK, 'site-three');
  const out = execFileSync(cli, ['page', results, '--out', site, '--viewer', DIST, '--title', 'Three results', '--captions', captions]).toString();
  console.log(out.trim().split('\n').map((l) => `# ${l}`).join('\n'));
  const html = fs.readFileSync(path.join(site, 'index.html'), 'utf8');
  assert.match(html, /<title>Three results<\/title>/);
  assert.match(html, /The &lt;rendered&gt; source, pose at the tracked point/);
  assert.ok(fs.existsSync(path.join(site, 'results', 'b-source', 'poster.jpg')));
  assert.ok(!fs.existsSync(path.join(site, 'results', 'c-demo', 'overlay.mp4')), 'the overlay video is no source');
  await openSite(site, [{ layout: 'proxy' }, { layout: 'both' }, { layout: 'proxy' }, { layout: 'both' }]);
  // The proxy-camera track with points.json beside it: written in the
  // source camera, as the track of `track --points` is.
  const mapped = JSON.parse(fs.readFileSync(path.join(site, 'results', 'd-points', 'track.json'), 'utf8'));
  assert.deepEqual([mapped.intrinsics.width, mapped.intrinsics.height], [crop.W, crop.H]);
  // 512 of 512: the crop is a shift by X0.
  assert.ok(Math.abs(mapped.intrinsics.cx - (TRACK.intrinsics.cx + crop.X0)) < 1e-9 && Math.abs(mapped.query[0] - (TRACK.query[0] + crop.X0)) < 1e-9,
    `mapped camera ${JSON.stringify(mapped.intrinsics)}, query ${mapped.query}`);
  assert.match(out, /d points: .*layout both.*mapped to the source camera/);
  // Written again over itself: replaced; over anything else: refused.
  execFileSync(cli, ['page', results, '--out', site, '--viewer', DIST]);
  assert.throws(() => execFileSync(cli, ['page', results, '--out', path.join(WORK, 'embed'), '--viewer', DIST], { stdio: 'pipe' }),
    (e) => /is not a page written by proxypose page/.test(e.stderr.toString()));
});
