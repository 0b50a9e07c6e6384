// The solver worker: decodes proxy videos (mediabunny demuxes, WebCodecs
// decodes, every frame in presentation order) and runs the wasm tracker on
// them, so the page stays responsive while it solves.
//
// One worker (and one wasm instance) serves every <proxypose-viewer> of a
// page: each solve names its element (`owner`), whose finished trackers are
// kept apart for re-smoothing, and messages are handled one at a time, so a
// page of a dozen clips solves them in turn instead of all at once.
//
// Messages in:  {type: 'solve', id, owner, jobs: [{blob|url, name}], config, sendFrames, sourceTrack, chain, depth}
//               {type: 'resmooth', id, owner, smooth}
//               {type: 'release', id, owner}
//               {type: 'metrics', id, track, gt, options}
//               {type: 'export', id, format: 'json'|'csv'|'tum', track, settings, fps}
//               {type: 'firstFrame', id, blob|url, name}
//               {type: 'render', id, width, height, config}
//               {type: 'proxyTrackGeometry', id, track, width, height, u, v}
//               {type: 'warmUp', id}: answers when the warm-up (see warmUp) has run
//               {type: 'trackInSource', id, track, geometry}
// Messages out: {type: 'progress'|'frames'|'track'|'done'|'error'|'result', id, ...}
//               A solve with `sendFrames` answers `done` with each proxy's
//               first frame (`first`, `framesFollow: true`), then one
//               `frames` message per proxy with its other frames
//               (`bitmaps`, frames 2 on; `job` of `jobs`).
//
// Everything about tracking is the solver's: the frame loop and its frame-1
// checks (Tracker = the solver's TrackSession), bundle adjustment, the file
// writers (trackJson/trackCsv/trackTum, byte-identical to the command
// line's), the frame-rate rule (frameRate) and the source↔proxy mapping
// (sourceTrackGeometry, trackInSource). This file only decodes and passes
// messages.
//
// A solve with `sourceTrack` whose camera is not the proxy's size (a track
// in the source camera, as `proxypose generate --track` writes it)
// re-solves its proxy: the solver recovers the
// proxy camera and query from that track and the proxy's size, the proxy is
// tracked in them (the config's camera and query give way), and every track
// sent back (`tracks`, also after re-smoothing) is mapped to the source
// camera; `proxy` holds them in the proxy camera, `geometry` the mapping.
//
// A solve with `chain` takes the proxies as consecutive generation windows
// of one long video (docs/long-videos.md) and chains them, as `proxypose
// chain` does: with `chain.manifest` (a parsed `proxypose.windows/1` file,
// `chain.name` its file name) in the manifest's order, each window tracked
// in its own camera from its own query and moved into the source camera
// (`windowsManifest`, `trackInSource`); with `chain: true` in the order
// given, each window's query found in its frame 1, all in the config's
// camera. Then the solver's `chain`: `tracks` is the one chained track,
// `raw` the windows' own tracks (in their proxy cameras: what is drawn over
// their frames, since every window's cube restarts at the canonical pose).
//
// A solve with `depth` ({blob, name}: a depth .npz of the one proxy video,
// docs/depth.md) makes its track metric with the solver's `applyDepth`, as
// `proxypose track --depth` does, and again after every re-smoothing; with
// `depthCamera: true` the file's intrinsics, when it has them, are the
// camera (sent back as `mapCamera`). This file only unpacks the .npz
// (readDepthNpz); the checks and the camera rule are the solver's.

import init, * as solver from './pkg/proxypose_solver.js';
import { Input, ALL_FORMATS, BlobSource, VideoSampleSink } from './vendor/mediabunny.mjs';

/** Whether this browser runs 128-bit SIMD wasm: it validates a function of
 * one SIMD instruction (i8x16.popcnt of a splat). */
const HAS_SIMD = WebAssembly.validate(new Uint8Array([
  0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 10, 1, 8, 0, 65, 0, 253, 15, 253, 98, 11,
]));
// The page's test flags, words of the worker's name (see startWorker in
// proxypose-viewer.js).
const FLAGS = new Set(self.name.split(' '));
// The SIMD build where the browser has SIMD, else the one without (the same
// solver, the same bits: its arithmetic is scalar IEEE either way). A worker
// flagged `no-simd` takes the fallback anyway, so the page can test it.
const SIMD = HAS_SIMD && !FLAGS.has('no-simd');
const ready = init({
  module_or_path: new URL(SIMD ? './pkg/proxypose_solver_bg.wasm' : './pkg/proxypose_solver_compat_bg.wasm', import.meta.url),
});

// Per element (`owner`), its last solve: the finished trackers, one per
// proxy, kept for re-smoothing; the jobs and tracker options (for
// re-bundling or re-chaining after re-smoothing); for a chain, the windows'
// geometries (null without a manifest).
const sessions = new Map();

/** Frees an element's trackers (a new solve, or the element left the page). */
function release(owner) {
  // Its frames still being made are of a track it no longer shows.
  showing.delete(owner);
  const s = sessions.get(owner);
  if (s) for (const t of s.trackers) t.free();
  sessions.delete(owner);
}

const post = (msg, transfer = []) => self.postMessage(msg, transfer);

/** Per element (`owner`), the solve whose frames are being made (see
 * `sendShown`). */
const showing = new Map();

/** Settles in a new task (a message to itself: timers are clamped when
 * nested), after the messages already waiting. */
const nextTask = () =>
  new Promise((resolve) => {
    const { port1, port2 } = new MessageChannel();
    port1.onmessage = () => {
      port1.close();
      resolve();
    };
    port2.postMessage(null);
  });

/** A user-facing reason why a file cannot be read. */
class ReadError extends Error {}

/** The `depth` array of a depth .npz (a zip of .npy files, stored or
 * deflated, as numpy's savez and savez_compressed write them):
 * `{data: Float32Array, frames, height, width, intrinsics}`, a `(H, W)`
 * array being one frame; `intrinsics` `{data, frames}` (`(N, 3, 3)` or
 * `(3, 3)`, in map pixels) when the file has them, else null. Only the
 * container is read here: the solver's applyDepth checks the maps (shape,
 * frame count, valid depth) and depthCamera the intrinsics, as the command
 * line does. */
async function readDepthNpz({ blob, name }) {
  const bad = (why) => new ReadError(`${name}: ${why}`);
  const buf = new Uint8Array(await blob.arrayBuffer());
  const dv = new DataView(buf.buffer);
  // The zip's end record is its last 22 bytes, before a comment if any.
  let end = -1;
  for (let i = buf.length - 22; i >= Math.max(0, buf.length - 22 - 0xffff); i--) {
    if (dv.getUint32(i, true) === 0x06054b50) {
      end = i;
      break;
    }
  }
  if (end < 0) throw bad('not an .npz file (no zip directory)');
  const entries = new Map();
  let p = dv.getUint32(end + 16, true);
  for (let k = dv.getUint16(end + 10, true); k > 0; k--) {
    if (p + 46 > buf.length || dv.getUint32(p, true) !== 0x02014b50) throw bad('not an .npz file (a broken zip directory)');
    const method = dv.getUint16(p + 10, true);
    const size = dv.getUint32(p + 20, true);
    const nameLen = dv.getUint16(p + 28, true);
    const entry = new TextDecoder().decode(buf.subarray(p + 46, p + 46 + nameLen));
    const local = dv.getUint32(p + 42, true);
    p += 46 + nameLen + dv.getUint16(p + 30, true) + dv.getUint16(p + 32, true);
    entries.set(entry, { method, size, local });
  }
  /** The .npy bytes of the array `key`, null when the file has none. */
  const npyOf = async (key) => {
    const e = entries.get(`${key}.npy`);
    if (!e) return null;
    const { method, size, local } = e;
    // Sizes and offsets past 4 GiB are in zip64 fields, not read here.
    if (size === 0xffffffff || local === 0xffffffff) throw bad(`"${key}" is over 4 GiB (zip64), which the page does not read`);
    const start = local + 30 + dv.getUint16(local + 26, true) + dv.getUint16(local + 28, true);
    const npy = buf.subarray(start, start + size);
    if (method === 0) return npy;
    if (method !== 8) throw bad(`"${key}" is compressed with zip method ${method}; numpy writes stored or deflated entries`);
    const stream = new Blob([npy]).stream().pipeThrough(new DecompressionStream('deflate-raw'));
    return new Uint8Array(await new Response(stream).arrayBuffer());
  };
  const depthNpy = await npyOf('depth');
  if (!depthNpy) throw bad('no "depth" array');
  const depth = npyFloat32(depthNpy, 'depth', bad);
  if (depth.shape.length !== 2 && depth.shape.length !== 3) {
    throw bad(`"depth" has shape (${depth.shape.join(', ')}); expected (N, H, W) or (H, W)`);
  }
  const [frames, height, width] = depth.shape.length === 3 ? depth.shape : [1, ...depth.shape];
  const kNpy = await npyOf('intrinsics');
  let intrinsics = null;
  if (kNpy) {
    const k = npyFloat32(kNpy, 'intrinsics', bad);
    const s = k.shape;
    const ok = (s.length === 2 && s[0] === 3 && s[1] === 3) || (s.length === 3 && s[0] > 0 && s[1] === 3 && s[2] === 3);
    if (!ok) throw bad(`"intrinsics" has shape (${s.join(', ')}); expected (N, 3, 3) or (3, 3)`);
    intrinsics = { data: k.data, frames: s.length === 3 ? s[0] : 1 };
  }
  return { data: depth.data, frames, height, width, intrinsics };
}

/** An .npy array `key` of float32 or float64 (C order) as float32, with its
 * shape: `{data, shape}`. */
function npyFloat32(b, key, bad) {
  const dv = new DataView(b.buffer, b.byteOffset, b.byteLength);
  if (b.length < 10 || b[0] !== 0x93 || new TextDecoder('latin1').decode(b.subarray(1, 6)) !== 'NUMPY') throw bad(`"${key}" is not an .npy array`);
  const at = b[6] === 1 ? 10 : 12;
  const len = b[6] === 1 ? dv.getUint16(8, true) : dv.getUint32(8, true);
  const header = new TextDecoder('latin1').decode(b.subarray(at, at + len));
  const descr = /'descr':\s*'([^']*)'/.exec(header)?.[1];
  const shape = (/'shape':\s*\(([^)]*)\)/.exec(header)?.[1] ?? '').split(',').map((x) => x.trim()).filter(Boolean).map(Number);
  if (/'fortran_order':\s*True/.test(header)) throw bad(`"${key}" is in Fortran order; write it in C order`);
  const n = shape.reduce((a, v) => a * v, 1);
  const bytes = { '<f4': 4, '<f8': 8 }[descr];
  if (!bytes) throw bad(`"${key}" is of type ${descr}; expected float32 or float64 (little-endian)`);
  if (b.length < at + len + n * bytes) throw bad(`"${key}" is shorter than its shape`);
  // A copy: the data need not be aligned to its element size in the file.
  const raw = b.slice(at + len, at + len + n * bytes).buffer;
  const data = bytes === 4 ? new Float32Array(raw) : Float32Array.from(new Float64Array(raw));
  return { data, shape };
}

/** The camera settings (`focal_px`, `principal_point`) that the depth map
 * `d`'s intrinsics give a `width × height` proxy (the solver's rule, as
 * `proxypose track --depth` takes them), null when the file has none. */
function depthCamera(d, width, height) {
  if (!d?.intrinsics) return null;
  try {
    return solver.depthCamera(d.intrinsics.data, d.intrinsics.frames, d.width, d.height, width, height);
  } catch (e) {
    throw new ReadError(`${d.name}: ${e.message}`);
  }
}

/** The tracks made metric by the session's depth map, when it has one. */
function withDepth(session, tracks) {
  const d = session.depth;
  if (!d) return tracks;
  try {
    return [solver.applyDepth(tracks[0], d.data, d.frames, d.height, d.width, session.trackerOptions)];
  } catch (e) {
    throw new ReadError(`${d.name}: ${e.message}`);
  }
}

async function openVideo(job) {
  let blob = job.blob;
  if (!blob) {
    let res;
    try {
      res = await fetch(job.url);
    } catch (e) {
      throw new ReadError(`${job.name}: cannot download it (${e.message})`);
    }
    if (!res.ok) throw new ReadError(`${job.name}: cannot download it (HTTP ${res.status})`);
    blob = await res.blob();
  }
  const input = new Input({ formats: ALL_FORMATS, source: new BlobSource(blob) });
  let track;
  try {
    track = await input.getPrimaryVideoTrack();
  } catch (e) {
    throw new ReadError(`${job.name}: not a video this page can read (MP4 or WebM expected): ${e.message}`);
  }
  if (!track) throw new ReadError(`${job.name}: the file has no video track`);
  if (!(await track.canDecode())) {
    throw new ReadError(`${job.name}: this browser cannot decode its ${track.codec ?? 'unknown'} video`);
  }
  return { input, track };
}

// Formats whose planes go to the solver as they are: it converts them to RGB
// with the same code the command line runs on FFmpeg's planes of the same
// file, so the page and the CLI track the same pixels. Anything else falls
// back to the canvas (whose own chroma reconstruction differs by up to ~18
// levels next to face edges).
const YUV_FORMATS = new Set(['I420', 'I420A', 'NV12']);

/** The stream's colour tags as its container and bitstream state them, null
 * where untagged (the solver then assumes BT.601 limited, as FFmpeg does). */
async function colourTags(track) {
  try {
    const c = await track.getColorSpace();
    return { matrix: c?.matrix ?? null, fullRange: c?.fullRange ?? null };
  } catch {
    return { matrix: null, fullRange: null };
  }
}

/** Yields every decoded frame of a video, in order: `{width, height, yuv,
 * layout}` for YUV 4:2:0 frames, else `{width, height, rgba}`; with `draw`,
 * also `canvas` holding the frame for display. With `stats`, adds the time
 * spent copying planes out to its `copy_ms`. With `keep`, every frame's
 * planes are a buffer of its own (the caller keeps them), else one buffer
 * is reused. */
async function* frames(job, { draw = false, stats = { copy_ms: 0 }, keep = false } = {}) {
  const { track } = await openVideo(job);
  const tags = await colourTags(track);
  const sink = new VideoSampleSink(track);
  let canvas = null;
  let ctx = null;
  let buffer = null;
  for await (const sample of sink.samples()) {
    try {
      const width = sample.displayWidth;
      const height = sample.displayHeight;
      const out = { width, height };
      if (YUV_FORMATS.has(sample.format)) {
        const size = sample.allocationSize();
        if (keep || !buffer || buffer.byteLength !== size) buffer = new Uint8Array(size);
        const c0 = performance.now();
        const planes = await sample.copyTo(buffer);
        stats.copy_ms += performance.now() - c0;
        const rect = sample.visibleRect;
        out.yuv = buffer;
        out.layout = {
          format: sample.format === 'I420A' ? 'I420' : sample.format,
          width: rect.width,
          height: rect.height,
          planes: planes.map((p) => ({ offset: p.offset, stride: p.stride })),
          matrix: tags.matrix,
          full_range: tags.fullRange,
          rotation: sample.rotation ?? 0,
        };
      }
      if (draw || !out.yuv) {
        if (!canvas || canvas.width !== width || canvas.height !== height) {
          canvas = new OffscreenCanvas(width, height);
          ctx = canvas.getContext('2d', { willReadFrequently: true, alpha: false });
        }
        sample.draw(ctx, 0, 0, width, height);
        if (!out.yuv) out.rgba = ctx.getImageData(0, 0, width, height).data;
        out.canvas = canvas;
      }
      yield out;
    } finally {
      sample.close();
    }
  }
}

/** A frame shown under the track, as an ImageBitmap (a promise): the
 * solver's RGB of a YUV frame (`frameRgba`), else the canvas's RGBA, so what
 * is drawn under the track is what was tracked (the browser's own drawing of
 * a YUV frame differs next to face edges, see YUV_FORMATS), and no frame is
 * converted twice. */
function shownFrame(rgba, width, height) {
  const data = rgba instanceof Uint8ClampedArray ? rgba : new Uint8ClampedArray(rgba.buffer, rgba.byteOffset, rgba.length);
  // Opaque sRGB bytes as they are: premultiplying or colour-converting
  // them is work that changes nothing here.
  return createImageBitmap(new ImageData(data, width, height), { premultiplyAlpha: 'none', colorSpaceConversion: 'none' });
}

async function frameCount(job) {
  let estimate;
  let count = 0;
  try {
    const { track } = await openVideo(job);
    const stats = await track.computePacketStats();
    count = stats.packetCount;
    estimate = stats.averagePacketRate;
  } catch (e) {
    if (e instanceof ReadError) throw e;
  }
  return { count, fps: solver.frameRate(Number.isFinite(estimate) ? estimate : undefined).fps };
}

/** "track i" in a solver message (bundle adjustment) named by its file. */
const nameTracks = (message, jobs) =>
  message.replace(/\btrack (\d+)\b/g, (m, i) => (jobs[Number(i)] ? jobs[Number(i)].name : m));

function bundleTracks(tracks, trackerOptions, jobs) {
  try {
    return solver.bundle(tracks, trackerOptions);
  } catch (e) {
    throw new ReadError(`bundle adjustment: ${nameTracks(e.message, jobs)}`);
  }
}

/** The windows of a chain solve in order: `{jobs, windows}`, `windows[w]`
 * the manifest's window (the solver's `windowsManifest`: its camera, query
 * and geometry) or null without a manifest. A manifest names its proxies;
 * every one must be among the dropped files and every dropped file in it. */
function chainWindows(chain, jobs) {
  if (!chain.manifest) return { jobs, windows: jobs.map(() => null) };
  const name = chain.name ?? 'the windows manifest';
  let m;
  try {
    m = solver.windowsManifest(chain.manifest);
  } catch (e) {
    throw new ReadError(`${name}: ${e.message}`);
  }
  const file = (p) => p.split(/[\\/]/).pop();
  const ordered = m.windows.map((w) => {
    const job = jobs.find((j) => j.name === file(w.proxy));
    if (!job) throw new ReadError(`${name}: window ${w.index}'s proxy ${w.proxy} is not among the dropped files (drop it with the manifest)`);
    return job;
  });
  const extra = jobs.find((j) => !ordered.includes(j));
  if (extra) throw new ReadError(`${extra.name}: the manifest ${name} names no such window`);
  return { jobs: ordered, windows: m.windows };
}

/** Window `w`'s tracker config: the manifest's camera and query, else the
 * config's camera with the query found in its frame 1, as `proxypose
 * chain` tracks a window. */
function windowConfig(config, window) {
  const c = { ...(config ?? {}) };
  delete c.query;
  // Smoothing off is `proxypose chain --no-smooth`: the pass over the whole
  // track is skipped, each window's own track is still smoothed.
  if (c.tracker?.smooth === null) c.tracker = { ...c.tracker, smooth: {} };
  if (!window) return c;
  delete c.fov_deg;
  return { ...c, ...window.camera, query: window.query };
}

/** The size a window's frames must have: the manifest's camera's, else
 * window 0's; the error names the file, as `proxypose chain` does. */
function checkWindowSize(frame, job, window, first) {
  if (window) {
    const k = window.geometry.intrinsics;
    if (frame.width !== k.width || frame.height !== k.height) {
      throw new ReadError(`${job.name}: ${frame.width}x${frame.height}, but the manifest's camera of window ${window.index} is ${k.width}x${k.height}`);
    }
  } else if (first && (frame.width !== first.width || frame.height !== first.height)) {
    throw new ReadError(`${job.name}: ${frame.width}x${frame.height}, but the first window ${first.name} is ${first.width}x${first.height}; ` +
      'the windows of one video share one size and camera');
  }
}

/** The windows' tracks chained by the solver (each moved into the source
 * camera first when the manifest gives one), an error naming the window's
 * file. */
function chainTracks(tracks, session) {
  const inSource = tracks.map((t, w) => (session.windows[w] ? solver.trackInSource(t, session.windows[w].geometry) : t));
  try {
    return solver.chain(inSource, session.trackerOptions);
  } catch (e) {
    throw new ReadError(`chaining the windows: ${nameTracks(e.message, session.jobs)}`);
  }
}

/** The config and geometry of re-solving the proxy of `sourceTrack` (a
 * source-camera track) whose frames are `width × height`: the solver's
 * proxy camera and query replace the config's. */
function sourceConfig(config, sourceTrack, width, height, name) {
  let geometry;
  try {
    geometry = solver.sourceTrackGeometry(sourceTrack, width, height);
  } catch (e) {
    throw new ReadError(`${name}: cannot re-solve the track in the source camera: ${e.message}`);
  }
  const k = geometry.intrinsics;
  const c = { ...(config ?? {}), focal_px: k.fx, principal_point: [k.cx, k.cy], query: geometry.query };
  delete c.fov_deg;
  return { config: c, geometry };
}

/** The tracks and settings a solve sends back: in the source camera when
 * it re-solved a source-camera track (no settings then: the proxy's do not
 * describe those numbers, as `generate --track` records none). */
function sent(session, tracks, settings) {
  if (!session.geometry) return { tracks, settings, proxy: null, geometry: null };
  return {
    tracks: tracks.map((t) => solver.trackInSource(t, session.geometry)),
    settings: settings.map(() => null),
    proxy: tracks,
    geometry: session.geometry,
  };
}

async function solve(msg) {
  // Wall-clock times (ms since the epoch, which the page and the worker
  // share) of the solve's start and answer: the page's `timing` tells from
  // them how long the request waited and the answer took to arrive.
  const startedAt = performance.timeOrigin + performance.now();
  await ready;
  const { id, owner, sendFrames, chain } = msg;
  // A chain's windows are tracked as windows, never re-solved as one
  // source-camera track.
  const sourceTrack = chain ? null : msg.sourceTrack;
  // A map is of one video, tracked in its own camera (as `proxypose track
  // --depth` takes it); a chain or a source-camera re-solve takes the
  // source's map (`chain --windows --da3`, `generate --track --depth`).
  if (msg.depth && (chain || sourceTrack || msg.jobs.length !== 1)) {
    throw new ReadError(`${msg.depth.name}: a depth map goes with one proxy video, tracked on its own`);
  }
  // Read first, so that a file the page cannot read is reported before the
  // proxy is solved.
  const depth = msg.depth ? { ...(await readDepthNpz(msg.depth)), name: msg.depth.name } : null;
  let config = msg.config;
  let geometry = null;
  let mapCamera = null;
  release(owner);
  const { jobs, windows } = chain ? chainWindows(chain, msg.jobs) : { jobs: msg.jobs, windows: null };
  let first = null;
  const trackers = [];
  const tracks = [];
  const settings = [];
  const timing = [];
  const firstShowns = [];
  const keptFrames = [];
  const fpsOf = [];
  for (let j = 0; j < jobs.length; j++) {
    const job = jobs[j];
    const t0 = performance.now();
    const { count, fps } = await frameCount(job);
    const countMs = performance.now() - t0;
    let tracker = null;
    let solveMs = 0;
    let n = 0;
    // The frames shown: the first made at once, the rest kept as decoded
    // and made after the track is sent (see `sendShown`).
    let firstShown = null;
    const kept = [];
    // Where a file's time goes (the page's `timing`): waiting for the next
    // frame (demux, decode, copying its planes out), solving, and keeping
    // or making the frames shown.
    const stats = { copy_ms: 0 };
    let waitMs = 0;
    let drawMs = 0;
    let w0 = performance.now();
    try {
      for await (const frame of frames(job, { stats, keep: sendFrames })) {
        waitMs += performance.now() - w0;
        if (!tracker) {
          // A track whose camera is the proxy's size is in the proxy camera.
          const k = sourceTrack?.intrinsics;
          if (k && (k.width !== frame.width || k.height !== frame.height)) {
            ({ config, geometry } = sourceConfig(msg.config, sourceTrack, frame.width, frame.height, job.name));
          }
          if (chain) {
            checkWindowSize(frame, job, windows[j], first);
            first ??= { name: job.name, width: frame.width, height: frame.height };
          }
          // The map's camera replaces the config's, as on the command line
          // where no camera is given; the page asks for it on a drop
          // (`depthCamera`) and shows it in its form, so a changed camera
          // applied later is the user's.
          mapCamera = msg.depthCamera ? depthCamera(depth, frame.width, frame.height) : null;
          if (mapCamera) {
            config = { ...(config ?? {}), ...mapCamera };
            delete config.fov_deg;
          }
          try {
            tracker = new solver.Tracker(frame.width, frame.height, chain ? windowConfig(msg.config, windows[j]) : config);
          } catch (e) {
            throw new ReadError(`${job.name}: ${e.message}`);
          }
        }
        const s0 = performance.now();
        let report;
        try {
          report = frame.yuv
            ? tracker.pushYuv(frame.yuv, frame.layout)
            : tracker.push(frame.rgba, frame.width, frame.height);
        } catch (e) {
          // Frame-1 refusals (no cube, a cube that fits no canonical pose)
          // say "frame 1" themselves.
          throw new ReadError(n === 0 ? `${job.name}: ${e.message}` : `${job.name}, frame ${n + 1}: ${e.message}`);
        }
        solveMs += performance.now() - s0;
        if (sendFrames) {
          const d0 = performance.now();
          if (n === 0) firstShown = shownFrame(frame.yuv ? tracker.frameRgba() : frame.rgba, frame.width, frame.height);
          else kept.push(frame.yuv ? { yuv: frame.yuv, layout: frame.layout } : { rgba: frame.rgba, width: frame.width, height: frame.height });
          drawMs += performance.now() - d0;
        }
        n++;
        post({ type: 'progress', id, job: j, jobs: jobs.length, frame: n, total: count, report });
        w0 = performance.now();
      }
      if (!tracker) throw new ReadError(`${job.name}: no frame could be decoded`);
      const s0 = performance.now();
      let track;
      try {
        track = tracker.finish();
      } catch (e) {
        throw new ReadError(`${job.name}: ${e.message}`);
      }
      solveMs += performance.now() - s0;
      trackers.push(tracker);
      tracks.push(track);
      settings.push(tracker.settings());
    } catch (e) {
      if (tracker && !trackers.includes(tracker)) tracker.free();
      for (const t of trackers) t.free();
      throw e;
    }
    // A first frame the browser was still making counts as drawing.
    const b0 = performance.now();
    if (firstShown) firstShowns.push(await firstShown);
    drawMs += performance.now() - b0;
    keptFrames.push(kept);
    fpsOf.push(fps);
    timing.push({
      frames: n, total_ms: performance.now() - t0, count_ms: countMs, decode_ms: waitMs - stats.copy_ms,
      copy_ms: stats.copy_ms, draw_ms: drawMs, solve_ms: solveMs, per_frame_ms: solveMs / n,
    });
  }
  const session = { trackers, jobs, trackerOptions: config?.tracker ?? {}, geometry, windows, depth };
  sessions.set(owner, session);
  const done = { type: 'done', id, ...combined(session, withDepth(session, tracks), settings), timing, mapCamera, fps: fpsOf };
  Object.assign(timing[0] ?? {}, { started_at: startedAt, answered_at: performance.timeOrigin + performance.now() });
  if (!sendFrames) {
    post(done);
    return;
  }
  post({ ...done, first: firstShowns, framesFollow: true }, firstShowns);
  const token = { owner };
  showing.set(owner, token);
  // Not awaited: the next message (the page's metrics, another element's
  // solve) is handled between frames, and the element's next solve stops
  // it (`release`).
  sendShown(id, keptFrames, fpsOf, token);
}

/** Makes and sends each proxy's frames after the first (kept by `solve`
 * as decoded), a `frames` message per proxy: after the track, so that the
 * page shows a track as soon as it is solved and its frames as they come. */
async function sendShown(id, keptFrames, fpsOf, token) {
  const jobs = keptFrames.length;
  for (let j = 0; j < jobs; j++) {
    const m = { type: 'frames', id, job: j, jobs, fps: fpsOf[j], bitmaps: [] };
    try {
      const made = [];
      for (const f of keptFrames[j]) {
        // A task a frame, so that messages that came meanwhile are handled
        // between frames (a bitmap's promise may settle without one).
        await nextTask();
        if (showing.get(token.owner) !== token) {
          for (const b of await Promise.all(made)) b.close();
          post({ type: 'frames', id, job: jobs - 1, jobs, fps: fpsOf[j], bitmaps: [], cancelled: true });
          return;
        }
        made.push(f.yuv ? shownFrame(solver.yuvRgba(f.yuv, f.layout), f.layout.width, f.layout.height) : shownFrame(f.rgba, f.width, f.height));
      }
      m.bitmaps = await Promise.all(made);
    } catch (e) {
      // The track is already the page's: a frame that cannot be shown is
      // reported with the frames, not as a failed solve.
      m.error = `frames of proxy ${j + 1} cannot be shown: ${e.message}`;
    }
    keptFrames[j] = null;
    post(m, m.bitmaps);
  }
  if (showing.get(token.owner) === token) showing.delete(token.owner);
}

/** What a solve or re-smoothing sends back for the proxies' `tracks`: one
 * chained track (`chain`: the jobs in window order), the bundle-adjusted
 * ones, or the track alone; `raw` the proxies' own. */
function combined(session, tracks, settings) {
  if (session.windows) {
    // `proxypose chain` writes the chained track without settings.
    const chained = chainTracks(tracks, session);
    return { tracks: [chained], settings: [null], proxy: null, geometry: null, raw: tracks, bundle: null, windowNames: session.jobs.map((j) => j.name) };
  }
  let out = tracks;
  let bundle = null;
  if (tracks.length > 1) {
    bundle = bundleTracks(tracks, session.trackerOptions, session.jobs);
    out = bundle.tracks;
  }
  return { ...sent(session, out, settings), raw: tracks, bundle };
}

function resmooth(msg) {
  const session = sessions.get(msg.owner);
  if (!session) throw new Error('nothing to re-smooth: solve a video first');
  // A chain's windows stay smoothed (see windowConfig).
  const own = session.windows && msg.smooth == null ? {} : msg.smooth;
  const tracks = session.trackers.map((t) => t.resmooth(own));
  const settings = session.trackers.map((t) => t.settings());
  session.trackerOptions = { ...session.trackerOptions, smooth: msg.smooth ?? null };
  post({ type: 'done', id: msg.id, ...combined(session, withDepth(session, tracks), settings), timing: null });
}

/** A track's file, written by the solver as the command line writes it. */
function exportTrack(msg) {
  switch (msg.format) {
    case 'json':
      return solver.trackJson(msg.track, msg.settings ?? null);
    case 'csv':
      return solver.trackCsv(msg.track);
    case 'tum':
      return solver.trackTum(msg.track, msg.fps ?? undefined);
    default:
      throw new Error(`unknown export format ${msg.format}`);
  }
}

async function firstFrame(msg) {
  for await (const { canvas, width, height } of frames(msg, { draw: true })) {
    const bitmap = canvas.transferToImageBitmap();
    post({ type: 'result', id: msg.id, width, height, bitmap }, [bitmap]);
    return;
  }
  throw new ReadError(`${msg.name}: no frame could be decoded`);
}

/** Set by the first request that decodes or solves: the warm-up stops at
 * its next frame, so that it delays a real request by a frame at most. */
let asked = false;

/** Times the warm-up solves the bundled example: one solve leaves code
 * the engine has not yet optimised, and the later ones are cheap
 * (docs/measurements.md, The page's first video). */
const WARM_UP_PASSES = 3;

/** Runs the page's whole path on the bundled example (examples/ beside
 * this file), `WARM_UP_PASSES` times, while the worker waits for its
 * first request: demuxing, decoding, copying the planes out and tracking
 * from them.
 *
 * Engines start wasm and JavaScript in baseline code and optimise a
 * function only once it has run hot, so a reader's first video would
 * otherwise be solved in the slow code. Resolves to
 * what it did (`{frames, ms, stopped}`); a page without the example, or a
 * worker flagged `no-warm-up`, skips it (`frames: 0`). Cheap requests
 * (settings, rendering) are answered between its frames. */
async function warmUp() {
  const t0 = performance.now();
  let n = 0;
  if (!FLAGS.has('no-warm-up')) {
    try {
      await ready;
      const job = { url: new URL('./examples/proxy.mp4', import.meta.url).href, name: 'warm-up' };
      for (let pass = 0; pass < WARM_UP_PASSES && !asked; pass++) n += await warmUpPass(job);
    } catch {
      // A warm-up that fails leaves the worker as it was, only colder.
    }
  }
  return { frames: n, ms: performance.now() - t0, stopped: asked };
}

/** One solve of the warm-up, stopped at the first request; the frames it
 * tracked. */
async function warmUpPass(job) {
  let tracker = null;
  let n = 0;
  try {
    for await (const frame of frames(job)) {
      if (asked || !frame.yuv) break;
      // No query: the tracker finds the cube in frame 1, as a chain's
      // windows are tracked.
      tracker ??= new solver.Tracker(frame.width, frame.height, {});
      tracker.pushYuv(frame.yuv, frame.layout);
      n++;
      await nextTask();
    }
    if (tracker && !asked) tracker.finish();
  } finally {
    tracker?.free();
  }
  return n;
}
const warmedUp = warmUp();

// One message at a time, in arrival order (see the top of the file).
let queue = Promise.resolve();
self.onmessage = (e) => {
  if (e.data?.type === 'solve' || e.data?.type === 'firstFrame') asked = true;
  queue = queue.then(() => handle(e.data));
};

async function handle(msg) {
  try {
    await ready;
    switch (msg.type) {
      case 'solve':
        await solve(msg);
        break;
      case 'resmooth':
        resmooth(msg);
        break;
      case 'release':
        release(msg.owner);
        post({ type: 'result', id: msg.id, value: null });
        break;
      case 'export':
        post({ type: 'result', id: msg.id, value: exportTrack(msg) });
        break;
      case 'metrics':
        post({ type: 'result', id: msg.id, value: solver.metrics(msg.track, msg.gt, msg.options ?? {}) });
        break;
      case 'firstFrame':
        await firstFrame(msg);
        break;
      case 'render': {
        const rgba = solver.renderCanonical(msg.width, msg.height, msg.config);
        post({ type: 'result', id: msg.id, value: rgba }, [rgba.buffer]);
        break;
      }
      case 'warmUp':
        // Answered once the warm-up has run (the page's benchmark waits
        // for it, as a user's first drop comes seconds after the page).
        post({ type: 'result', id: msg.id, value: await warmedUp });
        break;
      case 'info':
        post({
          type: 'result',
          id: msg.id,
          value: {
            version: solver.version(),
            simd: SIMD,
            defaults: solver.defaultConfig(),
            options: solver.optionTable(),
            faces: solver.faces(),
            vertices: solver.unitVertices(),
          },
        });
        break;
      case 'pointsFile':
        post({ type: 'result', id: msg.id, value: solver.pointsFile(msg.doc, msg.width ?? 0, msg.height ?? 0) });
        break;
      case 'proxyTrackGeometry':
        post({ type: 'result', id: msg.id, value: solver.proxyTrackGeometry(msg.track, msg.width, msg.height, msg.u, msg.v) });
        break;
      case 'trackInSource':
        post({ type: 'result', id: msg.id, value: solver.trackInSource(msg.track, msg.geometry) });
        break;
      case 'proxyCamera':
        post({ type: 'result', id: msg.id, value: solver.proxyCamera(msg.width, msg.height, msg.u, msg.v, msg.out, msg.config) });
        break;
      default:
        throw new Error(`unknown message ${msg.type}`);
    }
  } catch (err) {
    post({ type: 'error', id: msg.id, message: err instanceof ReadError ? err.message : `${err.message ?? err}` });
  }
}
