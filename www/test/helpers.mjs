// Shared set-up of the browser tests: the built site behind a local static
// server, Debian's Chromium through playwright-core, the native tracker for
// comparisons, and the sample cases when they are present.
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
export const PAGE_CASE = process.env.PROXYPOSE_PAGE_CASE ?? path.resolve(ROOT, '../shared/data/cases-page/diffusion-141');
export const WORK = path.join(OUT, 'work');
const TARGET = process.env.CARGO_TARGET_DIR ?? path.join(ROOT, 'target');
const CHROMIUM = process.env.CHROMIUM ?? '/usr/bin/chromium';

fs.mkdirSync(WORK, { recursive: true });

/** The sample cases (name, video, gt), or [] with a message when absent. */
export function cases() {
  if (!fs.existsSync(CASES)) {
    console.log(`# skipped sample cases: ${CASES} not found (they live beside the project, not in a clone)`);
    return [];
  }
  return fs.readdirSync(CASES).sort()
    .filter((n) => fs.existsSync(path.join(CASES, n, 'gt.json')) && fs.existsSync(path.join(CASES, n, 'video.mp4')))
    .map((name) => ({
      name,
      video: path.join(CASES, name, 'video.mp4'),
      gt: JSON.parse(fs.readFileSync(path.join(CASES, name, 'gt.json'), 'utf8')),
    }));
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

function nativeTool() {
  const exe = path.join(TARGET, 'release', 'examples', 'track_frames');
  if (!fs.existsSync(exe) || process.env.PROXYPOSE_REBUILD_NATIVE) {
    execFileSync('cargo', ['build', '--release', '-p', 'proxypose-web', '--example', 'track_frames'], { cwd: ROOT, stdio: 'inherit' });
  }
  return exe;
}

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

/** The native tracker on raw RGBA frames: {track, per_frame_ms, total_ms}. */
export function nativeTrack(file, width, height, config) {
  const cfg = path.join(WORK, `config-${process.pid}.json`);
  fs.writeFileSync(cfg, JSON.stringify(config));
  const out = execFileSync(nativeTool(), ['track', file, String(width), String(height), cfg], { maxBuffer: 1 << 28 });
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
