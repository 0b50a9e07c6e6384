// Shared set-up of the browser tests: the built site behind a local static
// server, Debian's Chromium through playwright-core, the native tracker and
// the command line for comparisons, and the proxy cases: the sample cases
// when they are present, else the project's own generated ones (make_cases).
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync, spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { serve } from './server.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
export const WWW = path.resolve(here, '..');
export const ROOT = path.resolve(WWW, '..');
export const DIST = path.join(WWW, 'dist');
export const OUT = path.join(WWW, 'test-output');
export const CASES = process.env.PROXYPOSE_CASES ?? path.resolve(ROOT, '../shared/data/cases');
/** The proxy with its frames as the page decodes them (cases-page/README.md). */
export const WORK = path.join(OUT, 'work');
const TARGET = process.env.CARGO_TARGET_DIR ?? path.join(ROOT, 'target');
const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';

fs.mkdirSync(WORK, { recursive: true });

/** Builds a native tool of the workspace when it is missing (or always with
 * PROXYPOSE_REBUILD_NATIVE); scripts/test-web.sh builds them up front. */
function cargoTool(exe, args) {
  if (!fs.existsSync(exe) || process.env.PROXYPOSE_REBUILD_NATIVE) {
    execFileSync('cargo', ['build', '--release', ...args], { cwd: ROOT, stdio: 'inherit' });
  }
  return exe;
}

/** The command line, `proxypose`. */
export const cliTool = () => cargoTool(path.join(TARGET, 'release', 'proxypose'), ['-p', 'proxypose', '--bin', 'proxypose']);

/** The window proxies of a long synthetic video that
 * generator-native/tests/chain.rs chains (examples/chain_windows.rs). */
export const chainWindowsTool = () =>
  cargoTool(path.join(TARGET, 'release', 'examples', 'chain_windows'), ['-p', 'proxypose', '--example', 'chain_windows']);

/** The case generator, `make_cases` (tests/make_cases.rs). */
const casesTool = () => cargoTool(path.join(TARGET, 'release', 'make_cases'), ['-p', 'proxypose-e2e', '--bin', 'make_cases']);

let version = null;
/** The generator's version string, which names its cache folder. */
export function generatorVersion() {
  version ??= execFileSync(casesTool(), ['--version']).toString().trim();
  return version;
}

/** Where the generated cases of this generator version live (under WORK, so
 * the server has them at /work/...). */
export const generatedDir = () => path.join(WORK, `cases-${generatorVersion().replace(/[^\w.-]+/g, '_')}`);

/** Reads the cases in `dir` (folders with gt.json and video.mp4), in `names`
 * order when given: {name, id, video, url, gt}. `id` is unique across the
 * sample and generated cases (for cache files); `url` is the video's address
 * on the test server. */
function readCases(dir, urlBase, idPrefix, names) {
  const all = names ?? fs.readdirSync(dir).sort();
  return all
    .filter((n) => fs.existsSync(path.join(dir, n, 'gt.json')) && fs.existsSync(path.join(dir, n, 'video.mp4')))
    .map((name) => ({
      name,
      id: `${idPrefix}${name}`,
      video: path.join(dir, name, 'video.mp4'),
      url: `${urlBase}/${name}/video.mp4`,
      gt: JSON.parse(fs.readFileSync(path.join(dir, name, 'gt.json'), 'utf8')),
    }));
}

/** Makes (or finds cached) generated cases: the six sample-like ones with
 * `samples`, else all of them; returns them in the generator's order. */
export function generatedCases({ samples = false } = {}) {
  const dir = generatedDir();
  const opt = samples ? ['--samples'] : [];
  execFileSync(casesTool(), ['gen', dir, ...opt], { stdio: ['ignore', 'inherit', 'inherit'] });
  const specs = JSON.parse(execFileSync(casesTool(), ['list', ...opt], { maxBuffer: 1 << 24 }).toString());
  const list = readCases(dir, `/work/${path.basename(dir)}`, `${path.basename(dir)}-`, specs.map((s) => s.name));
  if (list.length !== specs.length) throw new Error(`${dir}: ${specs.length - list.length} generated cases missing`);
  list.forEach((c, i) => { c.spec = specs[i]; });
  return list;
}

/** The sample cases when ../shared/data/cases (or PROXYPOSE_CASES) is there,
 * else the six generated sample-like cases; says which with a '#' line. */
export function cases() {
  if (fs.existsSync(CASES)) {
    const list = readCases(CASES, '/cases', '', null);
    console.log(`# using the sample cases in ${CASES} (${list.length})`);
    return list;
  }
  const list = generatedCases({ samples: true });
  console.log(`# using generated cases (${generatorVersion()}, ${list.map((c) => c.name).join(', ')}) in ${generatedDir()}: ` +
    `${CASES} not found (the sample cases live beside the project, not in a clone)`);
  return list;
}

export const hasFfmpeg = () => spawnSync('ffmpeg', ['-version']).status === 0;

/** Decodes a video to raw RGBA with the ffmpeg command line (cached). */
export function decodeRgba(video, name) {
  const out = path.join(WORK, `${name}.rgba`);
  if (!fs.existsSync(out)) {
    execFileSync('ffmpeg', ['-v', 'error', '-y', '-i', video, '-f', 'rawvideo', '-pix_fmt', 'rgba', out]);
  }
  return out;
}

/** The video's frames as raw yuv420p (FFmpeg's planes: what WebCodecs'
 * `copyTo` gives the page's worker for the same file), cached. */
export function decodeI420(video, name) {
  const out = path.join(WORK, `${name}.yuv`);
  if (!fs.existsSync(out)) {
    execFileSync('ffmpeg', ['-v', 'error', '-y', '-i', video, '-f', 'rawvideo', '-pix_fmt', 'yuv420p', out]);
  }
  return out;
}

const nativeTool = () => cargoTool(path.join(TARGET, 'release', 'examples', 'track_frames'), ['-p', 'proxypose-web', '--example', 'track_frames']);

/** The `proxypose` command line (built when missing). */
export function cliBinary() {
  const exe = path.join(TARGET, 'release', 'proxypose');
  if (!fs.existsSync(exe) || process.env.PROXYPOSE_REBUILD_NATIVE) {
    execFileSync('cargo', ['build', '--release', '-p', 'proxypose', '--bin', 'proxypose'], { cwd: ROOT, stdio: 'inherit' });
  }
  return exe;
}

/** The degraded synthetic sequence of the native tool (cached). */
export function synthFrames() {
  const dir = path.join(WORK, 'synth');
  if (!fs.existsSync(path.join(dir, 'meta.json'))) execFileSync(nativeTool(), ['synth', dir]);
  return { file: path.join(dir, 'frames.rgba'), meta: JSON.parse(fs.readFileSync(path.join(dir, 'meta.json'), 'utf8')) };
}

/** The native tracker on raw RGBA frames (with `i420`, raw yuv420p ones):
 * {track, per_frame_ms, total_ms}. */
export function nativeTrack(file, width, height, config, { i420 = false } = {}) {
  const cfg = path.join(WORK, `config-${process.pid}.json`);
  fs.writeFileSync(cfg, JSON.stringify(config));
  const out = execFileSync(nativeTool(), [i420 ? 'track-i420' : 'track', file, String(width), String(height), cfg], { maxBuffer: 1 << 28 });
  return JSON.parse(out.toString());
}

/** Largest difference between two tracks' poses, and any frame whose
 * status, face count or suspect flag differs. */
export function compareTracks(a, b) {
  let maxDiff = 0;
  const mismatches = [];
  if (a.frames.length !== b.frames.length) return { maxDiff: Infinity, mismatches: ['frame count'] };
  a.frames.forEach((fa, i) => {
    const fb = b.frames[i];
    for (let r = 0; r < 3; r++) {
      for (let c = 0; c < 3; c++) maxDiff = Math.max(maxDiff, Math.abs(fa.R[r][c] - fb.R[r][c]));
      maxDiff = Math.max(maxDiff, Math.abs(fa.t[r] - fb.t[r]));
    }
    if (fa.status !== fb.status || fa.faces !== fb.faces || fa.suspect !== fb.suspect) mismatches.push(i);
  });
  return { maxDiff, mismatches };
}

/** Starts the server (site at /, cases at /cases/, work files at /work/) and the browser. */
export async function start() {
  if (!fs.existsSync(path.join(DIST, 'index.html'))) throw new Error(`${DIST} is not built: npm --prefix www run build`);
  const mounts = { work: WORK };
  if (fs.existsSync(CASES)) mounts.cases = CASES;
  const server = await serve(DIST, mounts);
  const browser = await chromium.launch({
    executablePath: CHROMIUM,
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking'],
  });
  return { server, browser, url: server.url };
}

export async function newPage(browser, opts = {}) {
  const context = await browser.newContext({ viewport: { width: 1280, height: 1500 }, acceptDownloads: true, ...opts });
  const page = await context.newPage();
  page.errors = [];
  page.on('pageerror', (e) => page.errors.push(e.message));
  return { context, page };
}

/** Waits for the viewer element's `.track` (or its error message). */
export async function waitTrack(page, selector = 'proxypose-viewer', timeout = 60000) {
  await page.waitForFunction((sel) => {
    const v = document.querySelector(sel);
    const err = v?.shadowRoot?.querySelector('.status .msg.error');
    return v?.track || err;
  }, selector, { timeout });
  return page.evaluate((sel) => {
    const v = document.querySelector(sel);
    const err = v.shadowRoot.querySelector('.status .msg.error');
    if (!v.track && err) throw new Error(`viewer: ${err.textContent}`);
    return { track: v.track, timing: v.timing };
  }, selector);
}
