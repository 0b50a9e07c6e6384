// The same pixels everywhere: what the page's decoder (WebCodecs, through
// mediabunny's VideoSampleSink and VideoSample.copyTo, the worker's path)
// hands the solver must be what FFmpeg hands it in the command line
// (`ffmpeg -pix_fmt yuv420p`), byte for byte, on every frame. Every generated
// case (all sizes) and, when present, every sample video beside the project is
// decoded both ways and each frame's three planes are compared by SHA-256;
// a frame that differs is fetched whole and its differing bytes counted, so
// a failure says how far the decoders are apart.
import { test, before, after } from 'node:test';
import assert from 'node:assert/strict';
import crypto from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { execFileSync } from 'node:child_process';
import { start, newPage, generatedCases, ROOT, WORK } from './helpers.mjs';

let env;
before(async () => {
  env = await start();
});
after(async () => {
  await env?.browser.close();
  await env?.server.close();
});

/** FFmpeg's yuv420p planes of every frame (packed I420, no padding). */
function ffmpegFrames(video, width, height) {
  const raw = execFileSync('ffmpeg', ['-v', 'error', '-i', video, '-f', 'rawvideo', '-pix_fmt', 'yuv420p', '-'], { maxBuffer: 1 << 30 });
  const n = width * height + 2 * Math.ceil(width / 2) * Math.ceil(height / 2);
  const frames = [];
  for (let i = 0; i + n <= raw.length; i += n) frames.push(raw.subarray(i, i + n));
  return frames;
}

/** The stream's matrix tag as FFmpeg reads it. */
function ffprobeMatrix(video) {
  return execFileSync('ffprobe', ['-v', 'error', '-select_streams', 'v:0', '-show_entries', 'stream=color_space', '-of', 'csv=p=0', video]).toString().trim();
}

/** A tag (FFmpeg's or WebCodecs') as the solver resolves it (yuv.rs, YuvMatrix::from_tag). */
function matrixOf(tag) {
  const t = String(tag ?? '').toLowerCase();
  if (t === 'bt709') return 'bt709';
  if (['bt2020nc', 'bt2020-ncl', 'bt2020c'].includes(t)) return 'bt2020';
  return 'bt601';
}

/** In the page: every frame of `url` as the worker copies it out of WebCodecs,
 * its SHA-256, format and layout; with `keep`, frame `keep`'s bytes too. */
async function pageFrames(page, url, keep = -1) {
  return page.evaluate(async ({ url, keep }) => {
    const { Input, ALL_FORMATS, BlobSource, VideoSampleSink } = await import('/vendor/mediabunny.mjs');
    const blob = await (await fetch(url)).blob();
    const input = new Input({ formats: ALL_FORMATS, source: new BlobSource(blob) });
    const track = await input.getPrimaryVideoTrack();
    const out = { tags: await track.getColorSpace(), frames: [] };
    let i = 0;
    for await (const s of new VideoSampleSink(track).samples()) {
      const buf = new Uint8Array(s.allocationSize());
      const layout = await s.copyTo(buf);
      const hash = Array.from(new Uint8Array(await crypto.subtle.digest('SHA-256', buf)))
        .map((b) => b.toString(16).padStart(2, '0')).join('');
      const f = { format: s.format, width: s.visibleRect.width, height: s.visibleRect.height, layout, hash };
      if (i === keep) f.bytes = Array.from(buf);
      out.frames.push(f);
      s.close();
      i++;
    }
    return out;
  }, { url, keep });
}

/** The videos to compare: generated cases, and the sample videos beside the
 * project when they are there (copied under WORK, which the server serves). */
function videos() {
  const list = generatedCases().map((c) => ({ name: c.name, video: c.video, url: c.url, w: c.gt.intrinsics.width, h: c.gt.intrinsics.height }));
  const shared = path.resolve(ROOT, '../shared/data');
  let found = 0;
  for (const sub of ['cases', 'cases-hard', 'cases-page']) {
    const dir = path.join(shared, sub);
    if (!fs.existsSync(dir)) continue;
    for (const name of fs.readdirSync(dir).sort()) {
      const video = path.join(dir, name, 'video.mp4');
      if (!fs.existsSync(video)) continue;
      const gt = JSON.parse(fs.readFileSync(path.join(dir, name, 'gt.json'), 'utf8'));
      const copy = path.join(WORK, 'decoders', `${sub}-${name}.mp4`);
      fs.mkdirSync(path.dirname(copy), { recursive: true });
      fs.copyFileSync(video, copy);
      list.push({ name: `${sub}/${name}`, video: copy, url: `/work/decoders/${sub}-${name}.mp4`, w: gt.intrinsics.width, h: gt.intrinsics.height });
      found++;
    }
  }
  console.log(found ? `# decoders: ${found} sample videos from ${shared} too` : `# decoders: generated cases only (${shared} not found)`);
  return list;
}

test('WebCodecs in the page and FFmpeg decode every frame to the same YUV planes', async () => {
  const { context, page } = await newPage(env.browser);
  try {
    await page.goto(`${env.url}/index.html?no-sw`);
    const bad = [];
    let frames = 0;
    const list = videos();
    for (const v of list) {
      const ff = ffmpegFrames(v.video, v.w, v.h);
      const got = await pageFrames(page, v.url);
      assert.equal(got.frames.length, ff.length, `${v.name}: frame count`);
      // The colour tags the worker reads (the container's and bitstream's)
      // name the matrix FFmpeg decodes with (untagged: BT.601 in both).
      assert.equal(matrixOf(got.tags.matrix), matrixOf(ffprobeMatrix(v.video)), `${v.name}: colour matrix tag`);
      const differ = [];
      got.frames.forEach((f, i) => {
        assert.equal(f.format, 'I420', `${v.name} frame ${i}`);
        assert.deepEqual([f.width, f.height], [v.w, v.h]);
        if (f.hash !== crypto.createHash('sha256').update(ff[i]).digest('hex')) differ.push(i);
      });
      frames += got.frames.length;
      if (differ.length) {
        const one = await pageFrames(page, v.url, differ[0]);
        const a = one.frames[differ[0]].bytes;
        const b = ff[differ[0]];
        let n = 0;
        let max = 0;
        for (let k = 0; k < a.length; k++) {
          const d = Math.abs(a[k] - b[k]);
          if (d) n++;
          max = Math.max(max, d);
        }
        bad.push(`${v.name}: ${differ.length} frame(s) differ, first ${differ[0]} (${n} bytes, up to ${max} levels)`);
      }
    }
    console.log(`# decoders: ${list.length} videos, ${frames} frames compared; ${bad.length ? bad.join('; ') : 'every frame byte-identical'}`);
    assert.deepEqual(bad, []);
    assert.deepEqual(page.errors, []);
  } finally {
    await context.close();
  }
});
