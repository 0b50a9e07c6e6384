// <proxypose-viewer src="proxy.mp4" query="U,V" fov-deg="45">: solves a proxy
// video in the browser and shows the result. One script tag brings it in;
// the worker and the wasm files are found next to this module.
//
// On a project page, <proxypose-viewer track="track.json" src="proxy.mp4"
// source="video.mp4" layout="both" autoplay muted loop> is a compact player
// of a precomputed track: the solver is not loaded unless the reader
// re-solves. Every element of a page shares one worker (one wasm instance);
// an element with `src` and no `track` solves once scrolled into view, and
// off-screen elements pause. www/README.md lists the attributes.
//
// Properties: .track (proxypose.track/1 of the first proxy, or the chained
// track of a long video's windows), .tracks (all), .windowTracks (a chain's
// windows' own tracks), .bundle, .timing, .settings, .state ('idle' |
// 'loading' | 'solving' | 'ready' | 'error'), .framesShown (a promise: the
// track comes with each proxy's first frame, the other frames after it).
// Methods: solveFiles(files,
// {source, query, chain, depth}), resolve(),
// metrics(gt), trackFile('json'|'csv'|'tum'), downloadOverlayVideo().
// Events: 'track' (detail: the track), 'progress', 'solve-error'.
//
// The settings panel is built from the solver's option table, and the track
// files come from the solver's writers, so both match the command line's.

import { rotate, mulT, logSO3, videoCamera, project, cubeEdges, readTrack, isMetric } from './track-math.js';

const BASE = new URL('.', import.meta.url);

/** A module worker next to this file, also when the page is on another
 * origin. Its name carries the page address's test flags: `no-simd` loads
 * the solver built without SIMD, as a browser without SIMD would (a test of
 * the fallback), and `no-warm-up` skips the worker's warm-up (benchmarks
 * that time the solver beside it); the name, unlike a query, leaves the
 * worker's address, and so the offline cache, as they are. */
function startWorker() {
  const url = new URL('worker.js', BASE);
  const query = new URLSearchParams(location.search);
  const flags = ['no-simd', 'no-warm-up'].filter((f) => query.has(f));
  const options = { type: 'module', name: ['solver', ...flags].join(' ') };
  if (url.origin === location.origin) return new Worker(url, options);
  // Browsers refuse cross-origin worker scripts; a same-origin blob that
  // imports it works wherever the host allows CORS.
  const blob = new Blob([`import ${JSON.stringify(url.href)};`], { type: 'text/javascript' });
  return new Worker(URL.createObjectURL(blob), options);
}

/** Request/response over the worker; progress and frames messages go to
 * the request's `onEvent`, frames also after the answer (a solve's `done`
 * with `framesFollow`, until the last proxy's frames). */
class SolverClient {
  constructor() {
    this.worker = startWorker();
    this.next = 1;
    this.pending = new Map();
    this.events = new Map();
    this.worker.onmessage = (e) => {
      const m = e.data;
      if (m.type === 'progress' || m.type === 'frames') {
        this.events.get(m.id)?.(m);
        if (m.type === 'frames' && m.job === m.jobs - 1) this.events.delete(m.id);
        return;
      }
      const p = this.pending.get(m.id);
      if (!p) return;
      this.pending.delete(m.id);
      if (!(m.type === 'done' && m.framesFollow)) this.events.delete(m.id);
      if (m.type === 'error') p.reject(new Error(m.message));
      else p.resolve(m);
    };
    this.worker.onerror = (e) => {
      for (const p of this.pending.values()) p.reject(new Error(`solver worker failed: ${e.message ?? 'could not start'}`));
      this.pending.clear();
      this.events.clear();
    };
  }
  request(msg, { transfer = [], onEvent = null } = {}) {
    const id = this.next++;
    if (onEvent) this.events.set(id, onEvent);
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject });
      this.worker.postMessage({ ...msg, id }, transfer);
    });
  }
  /** The solver's description (version, option table, cube faces), asked once. */
  info() {
    this.infoPromise ??= this.request({ type: 'info' }).then((r) => r.value);
    return this.infoPromise;
  }
}

// One worker, and so one wasm instance, for every element of the page,
// started by the first element that needs the solver (an element that shows
// a finished track never does unless its reader re-solves).
let sharedClient = null;
const solverClient = () => (sharedClient ??= new SolverClient());

// Owner ids: the worker keeps each element's trackers apart.
let nextOwner = 1;

const STYLE = `
:host { display: block; font: 14px/1.4 system-ui, sans-serif; color: #e8e8ee; background: #15151b; border-radius: 8px; padding: 12px; }
* { box-sizing: border-box; }
.status { display: flex; gap: 12px; align-items: center; min-height: 28px; }
.status .msg { flex: 1; }
.status .msg.error { color: #ff7b7b; white-space: pre-wrap; }
progress { width: 220px; }
.grid { display: grid; grid-template-columns: minmax(0, 1fr) minmax(0, 1fr); gap: 12px; margin-top: 8px; }
.panel { background: #1e1e26; border-radius: 6px; padding: 8px; }
.panel h3 { margin: 0 0 6px; font-size: 13px; font-weight: 600; color: #aab; }
canvas.video, canvas.view3d { width: 100%; aspect-ratio: 1; background: #000; display: block; border-radius: 4px; }
canvas.view3d { cursor: grab; touch-action: none; }
.controls { display: flex; gap: 8px; align-items: center; margin-top: 6px; flex-wrap: wrap; }
.controls input[type=range] { flex: 1; min-width: 120px; }
.plots { display: grid; grid-template-columns: repeat(3, minmax(0, 1fr)); gap: 12px; margin-top: 12px; }
.plots canvas { width: 100%; height: 150px; display: block; }
.settings, .settings .more-grid { display: grid; grid-template-columns: repeat(auto-fill, minmax(170px, 1fr)); gap: 6px 12px; }
.settings details { grid-column: 1 / -1; }
.settings summary { cursor: pointer; font-size: 12px; color: #aab; margin: 4px 0; }
.settings label { display: flex; flex-direction: column; font-size: 12px; color: #aab; }
.settings label.check { flex-direction: row; align-items: center; gap: 6px; }
.settings input, .settings select { background: #101016; color: #eee; border: 1px solid #333; border-radius: 4px; padding: 3px 5px; }
button, .dl a { background: #2d5bd7; color: #fff; border: 0; border-radius: 4px; padding: 4px 10px; cursor: pointer; font: inherit; text-decoration: none; }
button:disabled { opacity: .5; cursor: default; }
.dl { display: flex; gap: 8px; flex-wrap: wrap; margin-top: 6px; }
.info { font-size: 12px; color: #aab; white-space: pre-wrap; }
.hidden { display: none !important; }
.row2 { display: grid; grid-template-columns: minmax(0, 1fr) minmax(0, 1fr); gap: 12px; margin-top: 12px; }
table.metrics { border-collapse: collapse; font-size: 12px; }
table.metrics td { padding: 1px 8px 1px 0; }
@media (max-width: 800px) { .grid, .row2, .plots { grid-template-columns: 1fr; } }
`;

const HTML = `
<style>${STYLE}</style>
<div class="status"><span class="msg">No video yet.</span><progress class="hidden" max="1" value="0"></progress></div>
<div class="grid">
  <div class="panel">
    <h3>Proxy video <span class="proxy-select"></span></h3>
    <canvas class="video" width="512" height="512"></canvas>
    <div class="controls">
      <button class="play" disabled>Play</button>
      <input class="scrub" type="range" min="0" max="0" value="0" step="1" disabled>
      <span class="frame-label">–</span>
    </div>
    <div class="controls">
      <label><input type="checkbox" class="show-quads" checked> detected faces</label>
      <label><input type="checkbox" class="show-cube" checked> reprojected cube</label>
      <label><input type="checkbox" class="show-axes" checked> axes</label>
    </div>
    <div class="info frame-info"></div>
  </div>
  <div class="panel">
    <h3>Trajectory (3D) <span class="backend"></span></h3>
    <canvas class="view3d" width="512" height="512"></canvas>
    <div class="info">Drag to orbit, wheel to zoom. Path: blue → orange in time, red where suspect.</div>
  </div>
</div>
<div class="plots">
  <div class="panel"><h3>Rotation from frame 1 (axis-angle, °)</h3><canvas class="plot-rot" width="480" height="150"></canvas></div>
  <div class="panel"><h3 class="trans-title">Translation from frame 1 (mm)</h3><canvas class="plot-trans" width="480" height="150"></canvas></div>
  <div class="panel"><h3>Reprojection RMS (px), suspect frames red</h3><canvas class="plot-rms" width="480" height="150"></canvas></div>
</div>
<div class="row2">
  <div class="panel">
    <h3>Settings</h3>
    <form class="settings"><span class="info">Loading the solver's settings…</span></form>
    <div class="controls"><button class="apply" disabled>Re-solve</button><span class="info apply-info"></span></div>
  </div>
  <div class="panel">
    <h3>Result</h3>
    <div class="dl">
      <button class="dl-json" disabled>Track JSON</button>
      <button class="dl-csv" disabled>CSV</button>
      <button class="dl-tum" disabled>TUM</button>
      <button class="dl-webm" disabled>Overlay video (WebM)</button>
    </div>
    <div class="info summary"></div>
    <div class="metrics-box"></div>
  </div>
</div>
`;

const SETTINGS_DEFAULT = { camera: 'fov' };

// The viewer's attributes for the solver's setting keys, to name a refused
// value the way it was given (the solver's messages start with the key).
const ATTRIBUTE = { fov_deg: 'fov-deg', focal_px: 'focal-px', query: 'query' };

// The embedding attributes (www/README.md has the table): `track`, `source`
// and `layout` make the element a compact player for a project page.
const LAYOUTS = ['proxy', 'source', 'both', '3d'];
const OVERLAYS = ['quads', 'cube', 'axes'];

const STAGE_STYLE = `
.stage { margin-top: 4px; }
.views { display: grid; gap: 12px; grid-template-columns: minmax(0, 1fr); align-items: start; }
.stage[data-layout=both] .views { grid-template-columns: minmax(0, var(--source-share, 1fr)) minmax(0, 1fr); }
.view { margin: 0; }
.view figcaption { font-size: 12px; color: #aab; margin-top: 4px; }
.frame { position: relative; width: 100%; aspect-ratio: var(--ar, 1); background: #000; border-radius: 4px; overflow: hidden; }
.frame video, .frame canvas { position: absolute; inset: 0; width: 100%; height: 100%; display: block; }
.frame video { object-fit: fill; }
.frame canvas.ov { pointer-events: none; }
.stage .controls input[type=range] { flex: 1; min-width: 80px; }
.stage button:focus-visible, .stage input:focus-visible, summary:focus-visible { outline: 2px solid #9cf; outline-offset: 2px; }
details.more { margin-top: 8px; }
details.more > summary { cursor: pointer; font-size: 12px; color: #aab; }
`;

const STAGE = `
<style>${STAGE_STYLE}</style>
<div class="views">
  <figure class="view v-source hidden"><div class="frame"><video class="vid-source" playsinline preload="none"></video><canvas class="ov ov-source" width="16" height="9"></canvas></div><figcaption>Source video, pose at the tracked point</figcaption></figure>
  <figure class="view v-proxy hidden"><div class="frame"><video class="vid-proxy" playsinline muted preload="none"></video><canvas class="ov ov-proxy" width="1" height="1"></canvas></div><figcaption>Proxy video</figcaption></figure>
  <figure class="view v-3d hidden"><div class="frame f3d"></div><figcaption>Trajectory (3D): drag to orbit, wheel to zoom</figcaption></figure>
</div>
<div class="controls">
  <button class="c-play" type="button" disabled>Play</button>
  <input class="c-scrub" type="range" min="0" max="0" value="0" step="1" aria-label="Frame" disabled>
  <span class="c-frame">–</span>
  <button class="c-resolve hidden" type="button">Re-solve in this browser</button>
</div>
`;

/** "16:9", "16/9" or "1.5" as a positive number, else null. */
function parseAspect(s) {
  const m = /^\s*([\d.]+)\s*(?:[:/]\s*([\d.]+))?\s*$/.exec(s);
  const r = m ? Number(m[1]) / (m[2] === undefined ? 1 : Number(m[2])) : NaN;
  return Number.isFinite(r) && r > 0 ? r : null;
}

export class ProxyPoseViewer extends HTMLElement {
  static get observedAttributes() {
    return ['src', 'query', 'fov-deg', 'focal-px', 'track'];
  }

  constructor() {
    super();
    this.root = this.attachShadow({ mode: 'open' });
    this.root.innerHTML = HTML;
    this.$ = (s) => this.root.querySelector(s);
    this.client = null;
    this.owner = nextOwner++;
    this._track = null;
    this.tracks = [];
    this.bundle = null;
    // A chain's windows' own tracks (each in its proxy's camera), drawn over
    // their frames; null unless the proxies were chained.
    this.windowTracks = null;
    this.timing = null;
    this.frames = []; // per proxy: ImageBitmap[]
    // Settles when the last solve's frames have all come (see _solve).
    this.framesShown = Promise.resolve();
    this._framesComplete = false;
    this.fps = [];
    this.current = 0; // which proxy is shown
    this.frame = 0;
    this.jobs = [];
    this.lastConfig = null;
    this.info = null;
    this.view3d = null;
    this.playing = false;
    // 'idle' (waiting to be scrolled into view), 'loading' (a track file),
    // 'solving', 'ready' (a track is shown) or 'error'.
    this.state = 'idle';
    this.inView = false;
    this._wire();
  }

  /** The track of the first proxy (bundled when several were solved). */
  get track() {
    return this._track;
  }

  connectedCallback() {
    if (this._connectedOnce) return this._observe();
    this._connectedOnce = true;
    this.compact = ['layout', 'track', 'source'].some((a) => this.hasAttribute(a));
    if (this.compact) this._buildStage();
    if (this.hasAttribute('track')) this._loadTrack();
    else if (this.getAttribute('src')) this._checkAttributes();
    this._observe();
  }

  disconnectedCallback() {
    this._observer?.disconnect();
    this._observer = null;
    this._pauseStage();
    // The worker keeps this element's trackers for re-smoothing; a removed
    // element needs them no more.
    if (this.client) this.client.request({ type: 'release', owner: this.owner }).catch(() => {});
  }

  attributeChangedCallback(name, old, value) {
    if (!this.isConnected || !this._connectedOnce || old === value) return;
    if (name === 'track' && value) this._loadTrack();
    else if (name === 'src' && value && !this.hasAttribute('track')) {
      this._started = false;
      if (this._checkAttributes()) this._maybeSolve();
    }
  }

  /** Watches whether the element is on screen: it solves only once seen
   * (so a page of a dozen clips solves the ones being looked at, in turn),
   * and its videos pause while it is scrolled away. */
  _observe() {
    if (this._observer || typeof IntersectionObserver === 'undefined') {
      if (!this._observer) this._onView(true);
      return;
    }
    this._observer = new IntersectionObserver((entries) => {
      for (const e of entries) this._onView(e.isIntersecting);
    });
    this._observer.observe(this);
  }

  _onView(visible) {
    this.inView = visible;
    if (visible) {
      this._maybeSolve();
      if (this.compact) this._stageInView();
      else if (this._resume && !this.playing && this._track) {
        this._resume = false;
        this.play();
      }
    } else {
      this._pauseStage(true);
    }
  }

  /** Solves the `src` attribute when the element has no `track`, is in view
   * and has not solved it yet. */
  _maybeSolve() {
    if (!this.inView || this._started || this.hasAttribute('track') || !this.getAttribute('src') || !this._attrsOk) return;
    this._solveAttributes();
  }

  _ensureClient() {
    if (!this.client) {
      this.client = solverClient();
      this.infoPromise = this.client.info().then((info) => {
        this.info = info;
        this._buildSettings(info.options);
        return info;
      });
    }
    return this.infoPromise;
  }

  /** Parses the attributes that the solver takes (src, query, fov-deg,
   * focal-px) into `this._attrSettings`, reporting a malformed one on the
   * element at once, before anything is loaded. */
  _checkAttributes() {
    this._attrsOk = false;
    const src = this.getAttribute('src');
    // A malformed attribute is reported, not silently replaced by a default.
    const refuse = (why) => {
      this._fail(new Error(why));
      return false;
    };
    let url;
    try {
      url = new URL(src, document.baseURI).href;
    } catch {
      return refuse(`src="${src}": not a valid URL`);
    }
    const settings = { ...SETTINGS_DEFAULT };
    // Attributes are parsed here (two numbers, a number); whether the values
    // make a usable camera is the solver's to say, by the rules the command
    // line uses, and its refusal is reported under the attribute's name.
    const attrs = {};
    const q = this.getAttribute('query');
    if (q) {
      const parts = q.split(',').map((x) => x.trim());
      if (!(parts.length === 2 && parts.every((x) => x !== '' && Number.isFinite(Number(x))))) {
        return refuse(`query="${q}": expected "U,V", two numbers in pixels`);
      }
      settings.query = q;
      attrs.query = q;
    }
    const fov = this.getAttribute('fov-deg');
    if (fov) {
      if (!Number.isFinite(Number(fov))) return refuse(`fov-deg="${fov}": expected a number of degrees`);
      settings.fov_deg = Number(fov);
      attrs.fov_deg = fov;
    }
    const f = this.getAttribute('focal-px');
    if (f) {
      if (!Number.isFinite(Number(f))) return refuse(`focal-px="${f}": expected a focal length in pixels`);
      Object.assign(settings, { camera: 'focal', focal_px: Number(f) });
      attrs.focal_px = f;
    }
    this._srcUrl = url;
    this._attrSettings = settings;
    this._attrValues = attrs;
    this._attrsOk = true;
    if (this.state === 'error') this.state = 'idle';
    return true;
  }

  /** Solves `src` with the attributes' settings (or `settings`, the form's
   * fields, given by re-solving a track; `sourceTrack`: that track, mapped
   * back to it when it is in the source camera, see resolve()). */
  _solveAttributes(settings = null, sourceTrack = null) {
    if (!this._checkAttributes()) return;
    this._started = true;
    this._sourceDoc = sourceTrack;
    this._chainSpec = null;
    this._depth = null;
    const src = this.getAttribute('src');
    this._attrs = settings ? {} : this._attrValues;
    this._pendingSettings = settings ?? this._attrSettings;
    return this.solveJobs([{ url: this._srcUrl, name: src.split('/').pop() || src }]);
  }

  /** Solves dropped files: `files` are the proxy videos; `source` (optional)
   * is the source video the query pixel was marked on. `chain`: the videos
   * are consecutive generation windows of one long video, chained into one
   * track as `proxypose chain` chains them: `true` in the order given, or
   * `{manifest, name}` with their parsed `proxypose.windows/1` file.
   * `depth`: a depth .npz of the one proxy (docs/depth.md), which makes
   * the track metric as `proxypose track --depth` does. */
  async solveFiles(files, { source = null, query = null, chain = null, depth = null } = {}) {
    const jobs = [...files].map((f) => ({ blob: f, name: f.name }));
    if (!jobs.length) {
      this._status('Drop at least one proxy video.', true);
      return;
    }
    this.source = source;
    this._sourceDoc = null;
    this._chainSpec = chain;
    this._depth = depth ? { blob: depth, name: depth.name } : null;
    // A dropped map's intrinsics are the camera of its first solve, then the
    // form's (which shows them) until the next drop, which gets back the
    // camera the form had before.
    if (this._cameraBeforeMap) {
      this._pendingSettings = { ...(this._pendingSettings ?? {}), ...this._cameraBeforeMap };
      this._cameraBeforeMap = null;
    }
    this._depthCamera = !!depth;
    if (query) this._pendingSettings = { ...(this._pendingSettings ?? SETTINGS_DEFAULT), query: query.join(',') };
    return this.solveJobs(jobs);
  }

  async solveJobs(jobs) {
    this.jobs = jobs;
    this.frames = [];
    this.fps = [];
    this._clearShown();
    this.state = 'solving';
    await this._ensureClient();
    if (this._pendingSettings) {
      this._applySettings(this._pendingSettings);
      this._pendingSettings = null;
    }
    // The compact player shows the proxy in a <video>; only the full viewer
    // draws the decoded frames itself.
    return this._solve(!this.compact);
  }

  async _solve(sendFrames) {
    const config = this._config();
    const t0 = performance.now();
    const sentAt = performance.timeOrigin + t0;
    this._busy(true);
    this._status(`${this._chainSpec ? 'Chaining' : 'Solving'} ${this.jobs.map((j) => j.name).join(', ')}…`);
    // Each proxy's first frame comes with the track, its other frames
    // after it (the worker makes them once the track is sent); they are
    // shown only with the track they belong to, so a failed solve leaves
    // nothing half-shown.
    const incoming = sendFrames ? { frames: [], shown: null } : null;
    if (incoming) {
      this._framesComplete = false;
      this.framesShown = new Promise((resolve) => (incoming.shown = resolve));
    }
    try {
      const r = await this.client.request(
        {
          type: 'solve', owner: this.owner, jobs: this.jobs, config, sendFrames,
          sourceTrack: this._sourceDoc ?? undefined, chain: this._chainSpec ?? undefined, depth: this._depth ?? undefined,
          depthCamera: this._depthCamera || undefined,
        },
        { onEvent: (m) => this._onWorkerEvent(m, incoming) },
      );
      if (incoming) {
        r.first.forEach((b, j) => (incoming.frames[j] = [b]));
        this.frames = incoming.frames;
        this.fps = r.fps;
      }
      this.lastConfig = config;
      this._depthCamera = false;
      if (r.mapCamera) {
        // The depth map's camera, shown in the form so that applying the
        // settings later keeps it.
        const pp = r.mapCamera.principal_point;
        const f = this.$('.settings').elements;
        this._cameraBeforeMap = Object.fromEntries(['camera', 'focal_px', 'principal_point'].filter((k) => f[k]).map((k) => [k, f[k].value]));
        this._applySettings({ camera: 'focal', focal_px: r.mapCamera.focal_px, principal_point: `${pp[0]},${pp[1]}` });
        this.lastConfig = this._config();
      }
      if (r.geometry) {
        // The proxy camera and query it was solved in, shown in the form
        // (the worker takes them from the source-camera track again).
        const k = r.geometry.intrinsics;
        this._applySettings({ camera: 'focal', focal_px: k.fx, principal_point: `${k.cx},${k.cy}`, query: r.geometry.query.join(',') });
        this.lastConfig = this._config();
      } else {
        this._sourceDoc = null;
      }
      if (r.timing?.[0]) Object.assign(r.timing[0], { sent_at: sentAt, received_at: performance.timeOrigin + performance.now() });
      this._finish(r, performance.now() - t0);
    } catch (e) {
      incoming?.shown();
      this._clearShown();
      this._fail(e);
    } finally {
      this._busy(false);
    }
  }

  /** Shows nothing: before a new solve and after a failed one. */
  _clearShown() {
    this.tracks = [];
    this._track = null;
    this.windowTracks = null;
    this.bundle = null;
    this.$('.proxy-select').innerHTML = '';
    this.$('.summary').textContent = '';
    const c = this.$('canvas.video');
    c.getContext('2d').clearRect(0, 0, c.width, c.height);
    for (const p of this.root.querySelectorAll('.plots canvas')) p.getContext('2d').clearRect(0, 0, p.width, p.height);
  }

  async _resmooth() {
    const config = this._config();
    const t0 = performance.now();
    this._busy(true);
    try {
      const r = await this.client.request({ type: 'resmooth', owner: this.owner, smooth: config.tracker.smooth ?? null });
      this.lastConfig = config;
      this._finish(r, performance.now() - t0, true);
    } catch (e) {
      this._fail(e);
    } finally {
      this._busy(false);
    }
  }

  // ---- a precomputed track (track="...") ----

  /** Fetches and shows the `track` attribute's file. No solver is loaded:
   * the file is read for drawing only (track-math.js, readTrack). */
  async _loadTrack() {
    const attr = this.getAttribute('track');
    const name = attr.split('/').pop() || attr;
    let url;
    try {
      url = new URL(attr, document.baseURI).href;
    } catch {
      return this._fail(new Error(`track="${attr}": not a valid URL`));
    }
    if (this.getAttribute('src') && !this._checkAttributes()) return;
    this.state = 'loading';
    this._status(`Loading ${name}…`);
    let doc;
    try {
      let res;
      try {
        res = await fetch(url);
      } catch (e) {
        throw new Error(`${name}: cannot download it (${e.message})`);
      }
      if (!res.ok) throw new Error(`${name}: cannot download it (HTTP ${res.status})`);
      const text = await res.text();
      try {
        doc = JSON.parse(text);
      } catch (e) {
        throw new Error(`${name}: not a JSON file (${e.message})`);
      }
      readTrack(doc, name);
    } catch (e) {
      return this._fail(e);
    }
    if (this.getAttribute('track') !== attr) return; // replaced meanwhile
    this._showTrack(doc, name);
  }

  /** Shows a finished track as if it had been solved here. */
  _showTrack(doc, name) {
    this.tracks = [doc];
    this._track = doc;
    this.windowTracks = null;
    this._depth = null;
    this.trackSettings = [doc.settings ?? null];
    this.bundle = doc.bundle ?? null;
    this.timing = null;
    this.lastConfig = null;
    const src = this.getAttribute('src');
    this.jobs = src && this._attrsOk ? [{ url: this._srcUrl, name: src.split('/').pop() || src }] : [];
    this.state = 'ready';
    const n = doc.frames.length;
    const det = doc.frames.filter((f) => f.status === 'detected').length;
    const susp = doc.frames.filter((f) => f.suspect).length;
    this._status(`${name}: ${n} frames, ${det} detected, ${susp} suspect (a precomputed track).`);
    this.$('.summary').textContent = this._summary();
    this._show(0);
    for (const b of this.root.querySelectorAll('.dl button, .play, .scrub')) b.disabled = false;
    this.$('.dl-webm').disabled = !this.jobs.length;
    this.$('.apply').disabled = !this.jobs.length;
    this.dispatchEvent(new CustomEvent('track', { detail: doc, bubbles: true, composed: true }));
    // Until the source's own size is known, its panel takes the track's
    // camera's shape (that of the source for a track of generate --track).
    if (this.sourceVideo && !this.hasAttribute('aspect') && !this.sourceVideo.videoWidth) {
      this._setAspect('.v-source', doc.intrinsics.width / doc.intrinsics.height);
    }
    this._sourceDoc = null;
    this._other = null;
    this._stageTrack();
    this._updateOther();
  }

  /** Re-solves the proxy (`src`) in this browser: with the camera and query
   * of the attributes, else of the shown track. A track in the source
   * camera (as `proxypose generate --track` writes it: its camera is not
   * the proxy's size) is re-solved in the proxy camera and query that the
   * solver recovers from it, and the new track is mapped back to the
   * source camera, so `.track` stays in the file's camera. Loads the
   * solver. */
  async resolve() {
    if (!this.getAttribute('src')) return;
    if (this._refuseMetric('re-solving')) return;
    const named = this._attrValues && Object.keys(this._attrValues).length;
    const t = this._track;
    let settings = null;
    if (!named && t) {
      const k = t.intrinsics;
      settings = { camera: 'focal', focal_px: k.fx, principal_point: `${k.cx},${k.cy}` };
      if (t.query) settings.query = t.query.join(',');
    }
    this.$('.c-resolve').disabled = true;
    try {
      // The worker tells the cameras apart by the proxy's frame size.
      await this._solveAttributes(settings, !named && t ? (this._sourceDoc ?? t) : null);
    } finally {
      this.$('.c-resolve').disabled = false;
    }
  }

  /** Refuses to re-solve a track in metres that the page has no depth map
   * of (true when it did): the new track would silently be unitless, and
   * the smoothing priors' weights are per scene unit², so re-smoothing the
   * metric poses would be wrong (`proxypose bundle` refuses such tracks
   * for the same reason). The track stays shown. */
  _refuseMetric(what) {
    if (!isMetric(this._track) || this._depth) return false;
    const attr = this.getAttribute('track');
    const name = attr ? attr.split('/').pop() || attr : 'the track';
    this._status(`${name} is in metres (made with a depth map); ${what} here would make a unitless track, ` +
      'as the page has no depth map of it: drop the proxy with its depth .npz, or run proxypose track --depth.', true);
    return true;
  }

  /** What the source panel and the proxy panel draw besides `.track`: the
   * same track in the other camera. After re-solving a source-camera track
   * it is the proxy-camera one the worker sent; for a proxy-camera track
   * with `source-query="U,V"` (the pixel the proxy was generated from, on
   * the source) it is the track in the source camera, mapped by the solver
   * (which this loads) through the released crop around that pixel. */
  async _updateOther(r = null) {
    this._other = r?.proxy?.[0] ?? null;
    if (this._other) return this._stageDraw();
    const t = this._track;
    const sq = this.getAttribute('source-query');
    if (!sq || !t || !this.sourceVideo) return;
    const report = (why) => {
      const message = `source-query="${sq}": ${why}`;
      this._status(message, true);
      this.dispatchEvent(new CustomEvent('solve-error', { detail: message, bubbles: true, composed: true }));
    };
    const q = sq.split(',').map((x) => x.trim());
    if (!(q.length === 2 && q.every((x) => x !== '' && Number.isFinite(Number(x))))) return report('expected "U,V", two numbers in source pixels');
    const v = this.sourceVideo;
    if (v.readyState < 1) {
      if (v.preload === 'none') v.preload = 'metadata';
      await new Promise((resolve) => {
        v.addEventListener('loadedmetadata', resolve, { once: true });
        v.addEventListener('error', resolve, { once: true });
      });
    }
    const [w, h] = [v.videoWidth, v.videoHeight];
    if (!w || !h || (t.intrinsics.width === w && t.intrinsics.height === h)) return;
    await this._ensureClient();
    try {
      const geometry = (await this.client.request({ type: 'proxyTrackGeometry', track: t, width: w, height: h, u: Number(q[0]), v: Number(q[1]) })).value;
      const other = (await this.client.request({ type: 'trackInSource', track: t, geometry })).value;
      if (this._track !== t) return;
      this._other = other;
      this._geometry = geometry;
    } catch (e) {
      return report(e.message);
    }
    this._stageDraw();
  }

  // ---- the compact player (layout, source, track) ----

  /** Builds the player: the panels of `layout`, one row of controls, and the
   * full viewer (plots, settings, downloads) folded away below. Malformed
   * attributes are reported on the element. */
  _buildStage() {
    const stage = document.createElement('div');
    stage.className = 'stage';
    stage.innerHTML = STAGE;
    this.$('.status').after(stage);
    const more = document.createElement('details');
    more.className = 'more';
    more.innerHTML = '<summary>Track details, settings and downloads</summary>';
    for (const el of this.root.querySelectorAll('.grid, .plots, .row2')) more.append(el);
    stage.after(more);
    more.addEventListener('toggle', () => {
      if (more.open && this._track) this._show(this.current);
    });
    this.more = more;

    const errors = [];
    const layout = this.getAttribute('layout');
    const src = this.getAttribute('src');
    const source = this.getAttribute('source');
    if (layout !== null && !LAYOUTS.includes(layout)) errors.push(`layout="${layout}": expected one of ${LAYOUTS.join(', ')}`);
    this.layout = LAYOUTS.includes(layout) ? layout : source ? (src ? 'both' : 'source') : 'proxy';
    if ((this.layout === 'source' || this.layout === 'both') && !source) errors.push(`layout="${this.layout}" needs source="video.mp4"`);
    const overlay = this.getAttribute('overlay');
    this.overlay = { quads: true, cube: true, axes: true };
    if (overlay !== null) {
      const words = overlay.split(/[\s,]+/).filter(Boolean);
      const bad = words.filter((w) => !OVERLAYS.includes(w) && w !== 'none');
      if (bad.length) errors.push(`overlay="${overlay}": expected some of ${OVERLAYS.join(', ')} (or none)`);
      else this.overlay = Object.fromEntries(OVERLAYS.map((o) => [o, words.includes(o)]));
    }
    const fps = this.getAttribute('fps');
    this.fpsAttr = null;
    if (fps !== null) {
      if (Number.isFinite(Number(fps)) && Number(fps) > 0) this.fpsAttr = Number(fps);
      else errors.push(`fps="${fps}": expected a positive frame rate`);
    }
    const aspect = this.getAttribute('aspect');
    let ar = null;
    if (aspect !== null) {
      ar = parseAspect(aspect);
      if (!ar) errors.push(`aspect="${aspect}": expected the source's width:height, as "16:9"`);
    }
    const url = (attr, value) => {
      try {
        return new URL(value, document.baseURI).href;
      } catch {
        errors.push(`${attr}="${value}": not a valid URL`);
        return null;
      }
    };

    stage.dataset.layout = this.layout;
    const sv = this.$('.vid-source');
    const pv = this.$('.vid-proxy');
    const show = (sel, on) => this.$(sel).classList.toggle('hidden', !on);
    show('.v-source', this.layout === 'source' || this.layout === 'both');
    show('.v-proxy', this.layout === 'proxy' || this.layout === 'both');
    show('.v-3d', this.layout === '3d');
    if (this.layout === '3d') this.$('.f3d').append(this.$('canvas.view3d'));
    this.sourceVideo = source && this.layout !== 'proxy' && this.layout !== '3d' ? sv : null;
    // The proxy is loaded also under layout="source": its length (it has one
    // frame per track frame) gives the frame rate when no fps= is given.
    this.proxyVideo = src && this.layout !== '3d' ? pv : null;
    if (this.sourceVideo) {
      const u = url('source', source);
      if (u) sv.src = u;
      sv.muted = this.hasAttribute('muted');
      sv.setAttribute('aria-label', `Source video ${source.split('/').pop()}`);
      this._setAspect('.v-source', ar ?? 16 / 9);
    }
    if (this.proxyVideo) {
      const u = url('src', src);
      if (u) pv.src = u;
      pv.muted = true;
      pv.setAttribute('aria-label', `Proxy video ${src.split('/').pop()}`);
    }
    const poster = this.getAttribute('poster');
    this.master = this.sourceVideo ?? (this.layout === 'proxy' ? this.proxyVideo : null);
    this.slave = this.master === this.sourceVideo && this.layout === 'both' ? this.proxyVideo : null;
    if (poster && this.master) {
      const u = url('poster', poster);
      if (u) this.master.poster = u;
    }
    for (const v of [this.sourceVideo, this.proxyVideo]) {
      if (!v) continue;
      v.addEventListener('loadedmetadata', () => {
        this._setAspect(v === sv ? '.v-source' : '.v-proxy', v.videoWidth / v.videoHeight);
        this._stageDraw();
      });
      v.addEventListener('error', () => {
        const which = v === sv ? 'source' : 'src';
        this._status(`${which}="${this.getAttribute(which)}": the video cannot be played (${v.error?.message || `error ${v.error?.code}`})`, true);
      });
    }
    if (this.master) this._wireMaster(this.master);
    // The proxy has one frame per track frame, so it loops natively; a source
    // may run longer than the track, and loops at the track's end instead.
    if (this.master && this.master === this.proxyVideo) this.master.loop = this.hasAttribute('loop');
    const play = this.$('.c-play');
    play.addEventListener('click', () => this._togglePlay());
    this.$('.c-scrub').addEventListener('input', (e) => this._stageSeek(Number(e.target.value)));
    this.$('.c-resolve').addEventListener('click', () => this.resolve());
    this.$('.c-resolve').classList.toggle('hidden', !(src && this.hasAttribute('track')));
    this._updatePlayButton();
    if (errors.length) this._fail(new Error(errors.join('; ')));
  }

  /** Reserves a panel's shape (no layout shift when its video loads). */
  _setAspect(sel, ar) {
    if (!(ar > 0)) return;
    this.$(`${sel} .frame`).style.setProperty('--ar', String(ar));
    // Side by side, columns as wide as their aspect ratios make the two
    // panels equally tall.
    this.$('.stage').style.setProperty(sel === '.v-source' ? '--source-share' : '--proxy-share', `${ar}fr`);
  }

  /** Frames per second of the shown videos: `fps=`, else the proxy's (one
   * frame per track frame), else 24. */
  _stageFps() {
    if (this.fpsAttr) return this.fpsAttr;
    const pv = this.proxyVideo;
    const n = this._track?.frames.length;
    if (pv && n && Number.isFinite(pv.duration) && pv.duration > 0) return n / pv.duration;
    return 24;
  }

  _wireMaster(m) {
    const onFrame = (now, meta) => {
      m.requestVideoFrameCallback(onFrame);
      this._onMasterTime(meta.mediaTime);
    };
    if (m.requestVideoFrameCallback) m.requestVideoFrameCallback(onFrame);
    else m.addEventListener('timeupdate', () => this._onMasterTime(m.currentTime));
    m.addEventListener('seeked', () => this._onMasterTime(m.currentTime));
    m.addEventListener('play', () => {
      this.slave?.play().catch(() => {});
      this._updatePlayButton();
    });
    m.addEventListener('pause', () => {
      this.slave?.pause();
      this._updatePlayButton();
    });
    m.addEventListener('ended', () => {
      if (this.hasAttribute('loop')) {
        m.currentTime = 0;
        m.play().catch(() => {});
      }
    });
  }

  /** The master video shows time `t`: draw that frame's pose, keep the proxy
   * beside it in step, and end (or loop) the clip at the track's last frame
   * when the source runs longer. */
  _onMasterTime(t) {
    const fps = this._stageFps();
    let i = Math.floor(t * fps + 0.01);
    const n = this._track?.frames.length;
    const m = this.master;
    if (n && i >= n && m === this.sourceVideo && !m.paused) {
      if (this.hasAttribute('loop')) {
        m.currentTime = 0;
        i = 0;
      } else {
        m.pause();
        i = n - 1;
      }
    }
    const s = this.slave;
    if (s && s.readyState >= 1) {
      const tol = (m.paused ? 0.5 : 1.5) / fps;
      if (Math.abs(s.currentTime - t) > tol) s.currentTime = m.paused ? (Math.min(i, (n ?? i + 1) - 1) + 0.5) / fps : t;
    }
    this._stageDraw(i);
  }

  /** Draws the pose of frame `i` over each shown video whose size is the
   * track's camera (a track from `proxypose generate --track` is in the
   * source's camera, one from `proxypose track` in the proxy's). */
  _stageDraw(i = this.stageFrame ?? 0) {
    if (!this.compact) return;
    this.stageFrame = i;
    const t = this._track;
    const n = t?.frames.length ?? 0;
    for (const [video, canvas] of [[this.sourceVideo, this.$('.ov-source')], [this.proxyVideo ?? (this.layout === 'proxy' ? null : undefined), this.$('.ov-proxy')]]) {
      if (video === undefined) continue;
      // A proxy panel without a video (a track alone) draws on black.
      const w = video ? video.videoWidth : t?.intrinsics.width;
      const h = video ? video.videoHeight : t?.intrinsics.height;
      if (!w || !h) continue;
      if (canvas.width !== w || canvas.height !== h) {
        canvas.width = w;
        canvas.height = h;
      }
      const ctx = canvas.getContext('2d');
      ctx.clearRect(0, 0, w, h);
      if (!video) {
        ctx.fillStyle = '#000';
        ctx.fillRect(0, 0, w, h);
      }
      if (!t || i >= n) continue;
      // The track, or the same track in the other camera (_updateOther).
      const fits = [t, this._other].find((x) => x && x.intrinsics.width === w && x.intrinsics.height === h);
      if (fits) drawPose(ctx, fits, i, this.overlay, this._palette());
      else if (video === this.sourceVideo && !this._warnedCamera && !this.hasAttribute('source-query')) {
        this._warnedCamera = true;
        this._status(`${this.getAttribute('track') ?? 'the track'} is in a ${t.intrinsics.width}×${t.intrinsics.height} camera but ` +
          `source="${this.getAttribute('source')}" is ${w}×${h}: no pose drawn on it (proxypose generate --track writes the track in the source's camera; ` +
          'for a track in the proxy camera give source-query="U,V", the pixel the proxy was generated from)', true);
      }
    }
    const scrub = this.$('.c-scrub');
    if (n) {
      const shown = Math.min(i, n - 1);
      scrub.max = n - 1;
      scrub.value = shown;
      scrub.disabled = false;
      const label = i < n ? `${shown + 1} / ${n}` : `– / ${n}`;
      this.$('.c-frame').textContent = label;
      scrub.setAttribute('aria-valuetext', `frame ${label}`);
      if (this.more?.open && shown !== this.frame) this.seek(shown);
    }
  }

  _stageSeek(i) {
    const fps = this._stageFps();
    if (this.master) {
      this.master.currentTime = (i + 0.5) / fps;
      if (this.slave) this.slave.currentTime = (i + 0.5) / fps;
    } else {
      this.seek(i);
      this._stageDraw(i);
    }
  }

  /** A track arrived (loaded or solved): draw it, and start playing if the
   * page asked for autoplay and the element is in view. */
  _stageTrack() {
    if (!this.compact) return;
    this.$('.c-play').disabled = false;
    if (this.layout === '3d') this._setup3d();
    this._stageDraw(this.stageFrame ?? 0);
    this._stageInView();
  }

  _stageInView() {
    if (!this.compact || !this.inView) return;
    for (const v of [this.sourceVideo, this.proxyVideo]) if (v && v.preload !== 'auto') v.preload = 'auto';
    const autoplay = this.hasAttribute('autoplay') && !this._autoplayed && (this._track || this.master);
    if (this._resume || autoplay) {
      this._autoplayed = true;
      this._resume = false;
      this._playStage();
    }
  }

  /** Pauses playback; `remember`: to resume when scrolled back into view. */
  _pauseStage(remember = false) {
    const playing = this.master ? !this.master.paused : this.playing;
    if (!playing) return;
    if (this.master) this.master.pause();
    else this.play();
    this._resume = remember;
  }

  _playStage() {
    if (this.master) {
      // Browsers refuse to start a video with sound unasked; say so.
      this.master.play().catch((e) => this._status(`Press Play to start (${e.message})`));
    } else if (!this.playing && this._track) {
      this.play();
    }
    this._updatePlayButton();
  }

  _togglePlay() {
    const playing = this.master ? !this.master.paused : this.playing;
    if (playing) this._pauseStage();
    else this._playStage();
    this._updatePlayButton();
  }

  _updatePlayButton() {
    const b = this.$('.c-play');
    if (!b) return;
    const playing = this.master ? !this.master.paused : this.playing;
    b.textContent = playing ? 'Pause' : 'Play';
    b.setAttribute('aria-label', playing ? 'Pause' : 'Play');
    if (this.master) b.disabled = false;
  }

  _fail(e) {
    this.state = 'error';
    const message = this._explain(e.message);
    this._status(message, true);
    this.dispatchEvent(new CustomEvent('solve-error', { detail: message, bubbles: true, composed: true }));
  }

  /** A solver message with its setting key (`fov_deg: ...`) named as the
   * user gave it: the attribute and its value, or the settings field. */
  _explain(message) {
    return message.replace(/\b(fov_deg|focal_px|principal_point|query|cube_edge): /, (m, key) => {
      if (this._attrs?.[key] !== undefined) return `${ATTRIBUTE[key]}="${this._attrs[key]}": `;
      const o = this.options?.find((x) => x.id === key);
      return o ? `${o.label}: ` : m;
    });
  }

  _finish(r, ms, resmoothed = false) {
    this.tracks = r.tracks;
    // A chain comes back with its windows in window order (a manifest's).
    this.windowTracks = r.windowNames ? r.raw : null;
    if (r.windowNames) this.jobs = r.windowNames.map((n) => this.jobs.find((j) => j.name === n));
    this.trackSettings = r.settings;
    this.bundle = r.bundle;
    if (r.timing) this.timing = { ...r.timing[0], all: r.timing, wall_ms: ms };
    this._track = r.tracks[0];
    const n = this._track.frames.length;
    const susp = this._track.frames.filter((f) => f.suspect).length;
    const det = this._track.frames.filter((f) => f.status === 'detected').length;
    const what = resmoothed ? 'Re-smoothed' : this.windowTracks ? `Chained ${this.windowTracks.length} windows,` : 'Solved';
    this._status(`${what} ${n} frames in ${ms.toFixed(0)} ms: ${det} detected, ${susp} suspect.`);
    this.$('.summary').textContent = this._summary();
    this.$('.proxy-select').innerHTML = '';
    if (this.tracks.length > 1) {
      const sel = document.createElement('select');
      this.tracks.forEach((_, i) => sel.add(new Option(`${i + 1}: ${this.jobs[i].name}`, i)));
      sel.value = String(this.current);
      sel.onchange = () => this._show(Number(sel.value));
      this.$('.proxy-select').append(sel);
    }
    this.state = 'ready';
    this._show(Math.min(this.current, this.tracks.length - 1));
    for (const b of this.root.querySelectorAll('.dl button, .apply, .play, .scrub')) b.disabled = false;
    this.dispatchEvent(new CustomEvent('track', { detail: this._track, bubbles: true, composed: true }));
    if (this.gt) this._showMetrics(this.gt);
    this._stageTrack();
    this._updateOther(r);
  }

  _summary() {
    const t = this._track;
    const k = t.intrinsics;
    const lines = [
      `${this.jobs[0]?.name ?? this.getAttribute('track') ?? ''}: ${k.width}×${k.height}, f = ${k.fx.toFixed(1)} px, cube edge ${isMetric(t) ? `${(1000 * t.cube_edge).toFixed(2)} mm` : t.cube_edge.toFixed(4)}`,
      `query ${t.query ? t.query.map((x) => x.toFixed(1)).join(', ') : '–'} (${t.init ?? '–'}), registration ${t.registration_px?.map((x) => x.toFixed(2)).join(', ') ?? '–'} px, smoothed: ${t.smoothed ?? '–'}`,
    ];
    const d = t.depth;
    if (isMetric(t)) {
      lines.push(`metric (a depth map's scale, lengths in m): ${d ? `${d.scale_m.toFixed(4)} m per scene unit; ` +
        `depth sampled in ${d.sampled} of ${d.frames} frames, prior on in ${d.used}; map error ${(100 * d.map_noise_rel).toFixed(1)} %, ` +
        `disagreement ${(100 * d.median_disagreement_rel).toFixed(1)} %${d.warning ? `; ${d.warning}` : ''}` : 'no depth block'}`);
    }
    if (this.timing) lines.push(`solve ${this.timing.per_frame_ms.toFixed(2)} ms/frame in wasm; file to track ${this.timing.wall_ms.toFixed(0)} ms`);
    if (this.bundle) lines.push(`bundle: scales ${this.bundle.scales.map((s) => s.toFixed(3)).join(', ')}, converged ${this.bundle.converged}`);
    const c = t.chain;
    if (c) {
      lines.push(`chain: ${c.windows.length} windows (${c.windows.map((w) => `${w.frames[0] + 1}–${w.frames[1] + 1}`).join(', ')}); ` +
        `drift (1-σ from the windows' uncertainties) ${c.drift.rot_std_deg.toFixed(3)}° and ${(100 * c.drift.depth_rel_std).toFixed(2)} % of depth at the end, ` +
        `${c.drift.rot_std_deg_per_100.toFixed(3)}°/100 frames; largest seam ${c.drift.max_seam_deg.toFixed(3)}°`);
    }
    return lines.join('\n');
  }

  _onWorkerEvent(m, incoming) {
    if (m.type === 'progress') {
      const p = this.$('progress');
      p.classList.remove('hidden');
      p.max = Math.max(1, m.total || m.frame);
      p.value = m.frame;
      this._status(`Proxy ${m.job + 1}/${m.jobs}: frame ${m.frame}${m.total ? ` of ${m.total}` : ''}`);
      this.dispatchEvent(new CustomEvent('progress', { detail: m }));
    } else if (m.type === 'frames' && incoming) {
      // After the track (see _solve): frames 2 on of proxy `m.job`.
      incoming.frames[m.job] = [...(incoming.frames[m.job] ?? []), ...m.bitmaps];
      if (m.job === m.jobs - 1) incoming.shown();
      if (incoming.frames !== this.frames) return;
      // A solve of the element stops the frames of its last one (the
      // worker's `release`); the next solve then asks for them again.
      if (m.job === m.jobs - 1 && !m.cancelled && !m.error) this._framesComplete = true;
      if (m.error) this._status(m.error, true);
      this._drawFrame();
    }
  }

  _status(text, error = false) {
    const s = this.$('.status .msg');
    s.textContent = text;
    s.classList.toggle('error', error);
    if (error) this.$('progress').classList.add('hidden');
  }

  _busy(b) {
    this.$('progress').classList.toggle('hidden', !b);
    this.$('.apply').disabled = b;
  }

  // ---- settings ----

  /** Builds the settings form from the solver's option table
   * (optionTable(): id, key, label, kind, default, unit, range, help), the
   * table the command line's --help is made from. */
  _buildSettings(options) {
    this.options = options;
    const form = this.$('.settings');
    form.innerHTML = '';
    // Which of the two camera fields is used (the solver takes one).
    const cam = document.createElement('label');
    cam.textContent = 'Camera ';
    const sel = document.createElement('select');
    sel.name = 'camera';
    sel.add(new Option('field of view', 'fov'));
    sel.add(new Option('focal length', 'focal'));
    cam.append(sel);
    form.append(cam);
    const more = document.createElement('details');
    const summary = document.createElement('summary');
    summary.textContent = 'More settings';
    const grid = document.createElement('div');
    grid.className = 'more-grid';
    more.append(summary, grid);
    for (const o of options) (o.advanced ? grid : form).append(this._field(o));
    form.append(more);
  }

  /** One form field for a setting of the option table. */
  _field(o) {
    const label = document.createElement('label');
    const range = [o.min != null && `${o.min_exclusive ? '>' : '≥'} ${o.min}`, o.max != null && `${o.max_exclusive ? '<' : '≤'} ${o.max}`]
      .filter(Boolean).join(', ');
    label.title = `${o.help}${range ? ` (${range})` : ''}${o.cli ? ` [${o.cli}]` : ` [--${o.id.replace(/_/g, '-')}]`}`;
    const input = document.createElement('input');
    input.name = o.id;
    input.dataset.key = o.key;
    const text = `${o.label}${o.unit ? ` (${o.unit})` : ''}`;
    if (o.kind === 'bool' || o.kind === 'switch') {
      input.type = 'checkbox';
      input.checked = o.default === true;
      label.className = 'check';
      label.append(input, text);
      return label;
    }
    if (o.kind === 'pixel') {
      input.type = 'text';
      input.placeholder = o.id === 'query' ? 'auto: found in frame 1' : 'frame centre';
    } else {
      input.type = 'number';
      input.step = o.kind === 'integer' ? '1' : 'any';
      if (o.min != null) input.min = o.min;
      if (o.max != null) input.max = o.max;
      input.value = o.default ?? '';
    }
    label.append(text, input);
    return label;
  }

  _applySettings(s) {
    const f = this.$('.settings').elements;
    for (const [k, v] of Object.entries(s)) if (f[k]) f[k].value = v;
  }

  /** The form as tracker settings (the solver's TrackSettings): every field
   * that differs from the table's default, at its key. */
  _config() {
    const f = this.$('.settings').elements;
    const pixel = (s) => {
      const q = s.split(',').map((x) => Number(x.trim()));
      return s.trim() && q.length === 2 && q.every(Number.isFinite) ? q : null;
    };
    const smoothOn = f.smooth ? f.smooth.checked : true;
    const config = { tracker: { smooth: smoothOn ? {} : null } };
    const set = (key, v) => {
      const parts = key.split('.');
      let o = config;
      for (const p of parts.slice(0, -1)) o = o[p] ??= {};
      o[parts.at(-1)] = v;
    };
    const camera = ['fov_deg', 'focal_px', 'principal_point'];
    for (const o of this.options ?? []) {
      const el = f[o.id];
      if (!el || o.kind === 'switch' || camera.includes(o.id)) continue;
      if (!smoothOn && o.key.startsWith('tracker.smooth.')) continue;
      let v;
      if (o.kind === 'bool') {
        if (el.checked === o.default) continue;
        v = el.checked;
      } else if (o.kind === 'pixel') {
        v = pixel(el.value);
        if (v === null) continue;
      } else {
        if (el.value === '') continue;
        v = Number(el.value);
        if (v === o.default) continue;
      }
      set(o.key, v);
    }
    if (f.camera?.value === 'focal' && f.focal_px?.value !== '') {
      config.focal_px = Number(f.focal_px.value);
      const pp = pixel(f.principal_point?.value ?? '');
      if (pp) config.principal_point = pp;
    } else if (f.fov_deg && f.fov_deg.value !== '') {
      config.fov_deg = Number(f.fov_deg.value);
    }
    return config;
  }

  get settings() {
    return this._config();
  }

  /** Applies the settings form: re-smoothing alone when only the weights
   * changed, a new detection otherwise. */
  async apply() {
    if (!this.jobs.length) return;
    if (this._refuseMetric('applying settings')) return;
    // From now on the settings are the form's, not the attributes'.
    this._attrs = null;
    const c = this._config();
    const same = this.lastConfig && JSON.stringify({ ...c, tracker: { ...c.tracker, smooth: 0 } }) ===
      JSON.stringify({ ...this.lastConfig, tracker: { ...this.lastConfig.tracker, smooth: 0 } });
    this.$('.apply-info').textContent = same ? 're-smoothing only' : 're-detecting';
    if (same) return this._resmooth();
    return this._solve(!this._framesComplete);
  }

  // ---- display ----

  _show(i) {
    this.current = i;
    const t = this.tracks[i];
    const n = t.frames.length;
    const s = this.$('.scrub');
    s.max = n - 1;
    this.frame = Math.min(this.frame, n - 1);
    s.value = this.frame;
    this._drawPlots();
    // The 3D view is a wasm module of its own: loaded only where it shows.
    if (!this.compact || this.layout === '3d' || this.more?.open) this._setup3d();
    this._drawFrame();
  }

  async _setup3d() {
    const t = this.tracks[this.current];
    if (!this.view3dPromise) {
      this.view3dPromise = (async () => {
        const web = await import(new URL('pkg/proxypose_web.js', BASE).href);
        await web.default({ module_or_path: new URL('pkg/proxypose_web_bg.wasm', BASE) });
        const canvas = this.$('.view3d');
        const dpr = Math.min(2, window.devicePixelRatio || 1);
        canvas.width = Math.round(canvas.clientWidth * dpr) || 512;
        canvas.height = Math.round(canvas.clientHeight * dpr) || 512;
        const v = await web.TrajectoryView.create(canvas, new URLSearchParams(location.search).has('webgl'));
        // Its cube (vertices, faces, colours) is the solver's.
        const info = await this._ensureClient();
        v.setCube(
          new Float32Array(info.vertices.flat()),
          new Uint32Array(info.faces.flatMap((f) => f.vertices)),
          new Uint8Array(info.faces.flatMap((f) => f.rgb)),
        );
        this.$('.backend').textContent = `(${v.backend})`;
        this._wire3d(canvas, v);
        return v;
      })().catch((e) => {
        this.$('.backend').textContent = `(3D view unavailable: ${e.message})`;
        return null;
      });
    }
    const v = await this.view3dPromise;
    this.view3d = v;
    if (!v) return;
    v.setTrack(
      new Float32Array(t.frames.flatMap((f) => f.t)),
      new Float32Array(t.frames.flatMap((f) => f.R.flat())),
      new Uint8Array(t.frames.map((f) => (f.suspect ? 1 : 0))),
      t.cube_edge,
    );
    v.setBoundaries(new Uint32Array(windowBoundaries(t)));
    v.setFrame(this.frame);
    v.render();
  }

  _wire3d(canvas, v) {
    let drag = null;
    canvas.addEventListener('pointerdown', (e) => {
      drag = [e.clientX, e.clientY];
      canvas.setPointerCapture(e.pointerId);
    });
    canvas.addEventListener('pointermove', (e) => {
      if (!drag) return;
      v.orbit((e.clientX - drag[0]) * 0.01, (e.clientY - drag[1]) * 0.01, 1);
      drag = [e.clientX, e.clientY];
      v.render();
    });
    canvas.addEventListener('pointerup', () => (drag = null));
    canvas.addEventListener('wheel', (e) => {
      e.preventDefault();
      v.orbit(0, 0, Math.exp(e.deltaY * 0.001));
      v.render();
    }, { passive: false });
  }

  seek(i) {
    const t = this.tracks[this.current];
    if (!t) return;
    this.frame = Math.max(0, Math.min(t.frames.length - 1, i));
    this.$('.scrub').value = this.frame;
    this._drawFrame();
    this._drawPlots();
    if (this.view3d) {
      this.view3d.setFrame(this.frame);
      this.view3d.render();
    }
  }

  /** Where frame `i` of the shown track is drawn from: the proxy's frame
   * and track, or for a chain the frame of the window it came from (the
   * earlier one for an overlap frame) and that window's own track, whose
   * cube restarts at the canonical pose in every window, so the chained
   * pose does not fit over the proxy. `{track, frame, bitmap, window}`. */
  _source(i) {
    const t = this.tracks[this.current];
    const c = t.chain;
    if (!c || !this.windowTracks) return { track: t, frame: i, bitmap: this.frames[this.current]?.[i], window: null };
    const w = t.frames[i].window ?? 0;
    const k = i - c.windows[w].frames[0];
    return { track: this.windowTracks[w], frame: k, bitmap: this.frames[w]?.[k], window: w };
  }

  /** Draws frame `i` of the shown proxy with the overlays on `ctx`. */
  drawOverlay(ctx, i, opts = this._overlayOptions()) {
    const t = this.tracks[this.current];
    const src = this._source(i);
    const k = src.track.intrinsics;
    ctx.canvas.width = k.width;
    ctx.canvas.height = k.height;
    ctx.fillStyle = '#000';
    ctx.fillRect(0, 0, k.width, k.height);
    if (src.bitmap) ctx.drawImage(src.bitmap, 0, 0);
    drawPose(ctx, src.track, src.frame, opts, this._palette());
    const f = t.frames[i];
    const lw = Math.max(1, k.width / 400);
    ctx.font = `${Math.round(12 * lw)}px system-ui, sans-serif`;
    ctx.fillStyle = f.suspect ? '#ff7b7b' : '#ddd';
    const where = src.window === null ? '' : ` window ${src.window + 1}${f.overlap ? ' (overlap)' : ''}`;
    ctx.fillText(`${i + 1}/${t.frames.length}${where} ${f.status}${f.suspect ? ' suspect' : ''}`, 6 * lw, 16 * lw);
  }

  /** Face colours by colour name, from the solver once it is loaded (a
   * display-only page draws the detected quads in white). */
  _palette() {
    return this.info ? Object.fromEntries(this.info.faces.map((x) => [x.color_name, x.rgb])) : {};
  }

  _overlayOptions() {
    return {
      quads: this.$('.show-quads').checked,
      cube: this.$('.show-cube').checked,
      axes: this.$('.show-axes').checked,
    };
  }

  _drawFrame() {
    const t = this.tracks[this.current];
    if (!t) return;
    const ctx = this.$('canvas.video').getContext('2d');
    this.drawOverlay(ctx, this.frame);
    const f = t.frames[this.frame];
    const w = t.chain ? `, window ${(f.window ?? 0) + 1}${f.overlap ? ' (overlap)' : ''}` : '';
    this.$('.frame-label').textContent = `${this.frame + 1} / ${t.frames.length}${w}`;
    this.$('.frame-info').textContent =
      `status ${f.status}, ${f.faces} face(s), RMS ${f.rms_px == null ? '–' : f.rms_px.toFixed(3) + ' px'}, ` +
      `rot σ ${f.rot_std_deg == null ? '–' : f.rot_std_deg.toFixed(2) + '°'}${f.suspect ? ', SUSPECT' : ''}` +
      // Only a metric track's position means something on its own.
      (isMetric(t) ? `, t (${f.t.map((x) => x.toFixed(4)).join(', ')}) m` : '');
  }

  _drawPlots() {
    const t = this.tracks[this.current];
    if (!t) return;
    const R0 = t.frames[0].R;
    const t0 = t.frames[0].t;
    const rot = t.frames.map((f) => logSO3(mulT(f.R, R0)).map((x) => (x * 180) / Math.PI));
    // A metric track's millimetres are real ones, and past a metre they
    // read better in metres; a unitless track's are scene units × 1000
    // (frame 1's depth taken as 1 m), as always.
    const metric = isMetric(t);
    const mm = t.frames.map((f) => f.t.map((x, j) => (x - t0[j]) * 1000));
    const metres = metric && mm.flat().some((x) => Math.abs(x) >= 1000);
    const tr = metres ? mm.map((r) => r.map((x) => x / 1000)) : mm;
    this.$('.trans-title').textContent = `Translation from frame 1 (${metres ? 'm' : 'mm'}${metric ? ', metric' : ''})`;
    const rms = t.frames.map((f) => [f.rms_px]);
    const suspect = t.frames.map((f) => f.suspect);
    const xyz = ['#ff5b5b', '#4fdc6a', '#5b9bff'];
    const marks = windowBoundaries(t);
    plot(this.$('.plot-rot'), rot, xyz, this.frame, suspect, false, marks);
    plot(this.$('.plot-trans'), tr, xyz, this.frame, suspect, false, marks);
    plot(this.$('.plot-rms'), rms, ['#f0c040'], this.frame, suspect, true, marks);
  }

  // ---- playback, downloads ----

  play() {
    const t = this.tracks[this.current];
    if (!t) return;
    this.playing = !this.playing;
    this.$('.play').textContent = this.playing ? 'Pause' : 'Play';
    const fps = this.fps[this.current] || 24;
    let last = performance.now();
    const tick = (now) => {
      if (!this.playing) return;
      if (now - last >= 1000 / fps) {
        last = now;
        this.seek((this.frame + 1) % t.frames.length);
      }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  _download(name, blob) {
    const a = document.createElement('a');
    a.href = URL.createObjectURL(blob);
    a.download = name;
    this.root.append(a);
    a.click();
    a.remove();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  }

  _baseName() {
    const base = (this.jobs[this.current]?.name ?? 'proxy').replace(/\.[^.]*$/, '');
    return this.windowTracks ? `${base}-chain` : base;
  }

  /** The shown track's file as text, written by the solver exactly as the
   * command line writes it: `format` is 'json' (with the settings it was
   * solved with), 'csv' or 'tum' (timestamps from the video's frame rate). */
  async trackFile(format) {
    const i = this.current;
    await this._ensureClient();
    const r = await this.client.request({
      type: 'export', format, track: this.tracks[i], settings: this.trackSettings?.[i] ?? null, fps: this.fps[i],
    });
    return r.value;
  }

  /** Records the overlay, frame by frame at the video's rate, as WebM. */
  async overlayVideo() {
    await this.framesShown;
    const t = this.tracks[this.current];
    const canvas = document.createElement('canvas');
    const ctx = canvas.getContext('2d');
    this.drawOverlay(ctx, 0);
    const fps = this.fps[this.current] || 24;
    const stream = canvas.captureStream(0);
    const [vt] = stream.getVideoTracks();
    const mime = ['video/webm;codecs=vp9', 'video/webm;codecs=vp8', 'video/webm'].find((m) => MediaRecorder.isTypeSupported(m));
    const rec = new MediaRecorder(stream, { mimeType: mime, videoBitsPerSecond: 8e6 });
    const chunks = [];
    rec.ondataavailable = (e) => e.data.size && chunks.push(e.data);
    const stopped = new Promise((r) => (rec.onstop = r));
    rec.start();
    for (let i = 0; i < t.frames.length; i++) {
      this.drawOverlay(ctx, i);
      vt.requestFrame();
      await new Promise((r) => setTimeout(r, 1000 / fps));
    }
    rec.stop();
    await stopped;
    return new Blob(chunks, { type: 'video/webm' });
  }

  async downloadOverlayVideo() {
    const b = this.$('.dl-webm');
    b.disabled = true;
    b.textContent = 'Recording…';
    try {
      this._download(`${this._baseName()}-overlay.webm`, await this.overlayVideo());
    } finally {
      b.disabled = false;
      b.textContent = 'Overlay video (WebM)';
    }
  }

  /** The paper's metrics of the shown track against a gt.json object. */
  async metrics(gt, options = {}) {
    await this._ensureClient();
    const r = await this.client.request({ type: 'metrics', track: this.tracks[this.current], gt, options });
    return r.value;
  }

  async _showMetrics(gt) {
    this.gt = gt;
    if (!this._track) return;
    try {
      const m = await this.metrics(gt, { exclude_dropped: true });
      const rows = [['ATE', m.ate_mm, 'mm'], ['ARE', m.are_deg, '°'], ['RPE-t', m.rpe_t_mm, 'mm'], ['RPE-r', m.rpe_r_deg, '°'],
        ['2D-dist', m.dist_2d_px, 'px'], ['ADD', (m.add ?? NaN) * 1000, 'mm']];
      this.$('.metrics-box').innerHTML = '<h3>Against ground truth</h3><table class="metrics">' +
        rows.map(([a, b, c]) => `<tr><td>${a}</td><td>${b.toFixed(3)}</td><td>${c}</td></tr>`).join('') + '</table>';
    } catch (e) {
      this.$('.metrics-box').textContent = `Ground truth: ${e.message}`;
    }
  }

  /** Shows the paper's metrics against a dropped gt.json. */
  setGroundTruth(gt) {
    return this._showMetrics(gt);
  }

  _wire() {
    this.$('.scrub').addEventListener('input', (e) => this.seek(Number(e.target.value)));
    this.$('.play').addEventListener('click', () => this.play());
    for (const c of ['.show-quads', '.show-cube', '.show-axes']) this.$(c).addEventListener('change', () => this._drawFrame());
    this.$('.apply').addEventListener('click', () => this.apply());
    this.$('.settings').addEventListener('submit', (e) => {
      e.preventDefault();
      this.apply();
    });
    for (const [button, format, suffix, type] of [
      ['.dl-json', 'json', '.track.json', 'application/json'],
      ['.dl-csv', 'csv', '.csv', 'text/csv'],
      ['.dl-tum', 'tum', '.tum.txt', 'text/plain'],
    ]) {
      this.$(button).addEventListener('click', async () => {
        try {
          this._download(`${this._baseName()}${suffix}`, new Blob([await this.trackFile(format)], { type }));
        } catch (e) {
          this._fail(e);
        }
      });
    }
    this.$('.dl-webm').addEventListener('click', () => this.downloadOverlayVideo());
    // Clicking frame 1 of the proxy marks the query pixel there.
    this.$('canvas.video').addEventListener('click', (e) => {
      if (this.frame !== 0 || !this._track || this.source) return;
      const c = e.currentTarget;
      const r = c.getBoundingClientRect();
      const u = ((e.clientX - r.left) / r.width) * c.width - 0.5;
      const v = ((e.clientY - r.top) / r.height) * c.height - 0.5;
      this.$('.settings').elements.query.value = `${u.toFixed(1)},${v.toFixed(1)}`;
      this.apply();
    });
  }

  /** Marks the query on the source video: maps it through the released
   * crop (docs/generation.md) and re-solves with the proxy's camera.
   * `camera`: `{fov_deg}` of the crop (default 45, the released camera) or
   * `{focal_px}` of the source, and `principal_point`, as `proxypose
   * generate` takes them. */
  async setSourceQuery(width, height, u, v, camera = {}) {
    await this._ensureClient();
    const out = this._track?.intrinsics.width ?? 512;
    const r = await this.client.request({ type: 'proxyCamera', width, height, u, v, out, config: camera });
    const p = r.value;
    const f = this.$('.settings').elements;
    f.camera.value = 'focal';
    f.focal_px.value = p.intrinsics.fx;
    f.principal_point.value = `${p.intrinsics.cx},${p.intrinsics.cy}`;
    f.query.value = p.query.map((x) => x.toFixed(2)).join(',');
    return this.jobs.length ? this.apply() : p;
  }

  /** Reads the released annotator's points file (its text), checked
   * against a `width × height` source (0: unchecked), by the solver's
   * reader: `{video_path, frame_index, groups: {name: [[u, v], ...]}}`. */
  async readPoints(text, width = 0, height = 0) {
    let doc;
    try {
      doc = JSON.parse(text);
    } catch (e) {
      throw new Error(`not a points file: invalid JSON (${e.message})`);
    }
    return JSON.parse(await this.pointsJson(doc, width, height));
  }

  /** The annotator's points.json text of a points document, checked and
   * written by the solver (the bytes `proxypose generate --points` reads). */
  async pointsJson(doc, width = 0, height = 0) {
    await this._ensureClient();
    return (await this.client.request({ type: 'pointsFile', doc, width, height })).value;
  }

  /** Decodes the first frame of a video (for marking the query on it). */
  async firstFrame(file) {
    await this._ensureClient();
    return this.client.request({ type: 'firstFrame', blob: file, name: file.name });
  }
}

/** Draws the pose of frame `i` of `track` in its own camera (its
 * intrinsics, shifted by its registration) on `ctx`, whose canvas has the
 * camera's pixel size: the detected quads (`opts.quads`, coloured by
 * `palette[color]`), the reprojected cube (`opts.cube`, hidden edges dashed)
 * and the axes at the tracked point (`opts.axes`, x red, y green, z blue,
 * 0.8 edge long, a white dot at the origin). Poses use OpenCV pixels
 * (centres at integers), the canvas puts centres at +0.5. */
function drawPose(ctx, track, i, opts, palette = {}) {
  const f = track.frames[i];
  if (!f) return;
  const k = track.intrinsics;
  const cam = videoCamera(track);
  const lw = Math.max(1, Math.max(k.width, k.height) / 400);
  ctx.save();
  ctx.translate(0.5, 0.5);
  if (opts.quads) {
    for (const q of f.corners ?? []) {
      const c = palette[q.color] ?? [255, 255, 255];
      ctx.beginPath();
      q.corners.forEach(([u, v], j) => (j ? ctx.lineTo(u, v) : ctx.moveTo(u, v)));
      ctx.closePath();
      ctx.lineWidth = 3 * lw;
      ctx.strokeStyle = '#000';
      ctx.stroke();
      ctx.lineWidth = 1.5 * lw;
      ctx.strokeStyle = `rgb(${c})`;
      ctx.stroke();
      for (const [u, v] of q.corners) {
        ctx.fillStyle = '#ff0';
        ctx.fillRect(u - 1.5 * lw, v - 1.5 * lw, 3 * lw, 3 * lw);
      }
    }
  }
  const edges = cubeEdges(f.R, f.t, track.cube_edge);
  if (opts.cube && edges.every((e) => e.from[2] > 0 && e.to[2] > 0)) {
    for (const e of edges) {
      ctx.beginPath();
      ctx.moveTo(...project(cam, e.from));
      ctx.lineTo(...project(cam, e.to));
      ctx.setLineDash(e.visible ? [] : [4 * lw, 4 * lw]);
      ctx.lineWidth = (e.visible ? 1.5 : 1) * lw;
      ctx.strokeStyle = f.suspect ? 'rgba(255,80,80,.95)' : 'rgba(255,255,255,.9)';
      ctx.stroke();
    }
    ctx.setLineDash([]);
  }
  if (opts.axes && f.t[2] > 0) {
    const o = project(cam, f.t);
    const cols = ['#ff3b3b', '#3bff5a', '#3b8bff'];
    for (let a = 0; a < 3; a++) {
      const d = [0, 0, 0];
      d[a] = 0.8 * track.cube_edge;
      const p = rotate(f.R, d);
      const e = [f.t[0] + p[0], f.t[1] + p[1], f.t[2] + p[2]];
      if (e[2] <= 0) continue;
      ctx.beginPath();
      ctx.moveTo(...o);
      ctx.lineTo(...project(cam, e));
      ctx.lineWidth = 4 * lw;
      ctx.strokeStyle = '#000';
      ctx.stroke();
      ctx.lineWidth = 2.5 * lw;
      ctx.strokeStyle = cols[a];
      ctx.stroke();
    }
    ctx.beginPath();
    ctx.arc(o[0], o[1], 2 * lw, 0, 2 * Math.PI);
    ctx.fillStyle = '#fff';
    ctx.fill();
  }
  ctx.restore();
}

/** A chained track's window boundaries, the first frame of every window
 * after the first (none for a single track): the plots and the 3D view mark
 * the same frames, so a seam reads the same in both. */
function windowBoundaries(track) {
  return track.chain ? track.chain.windows.slice(1).map((w) => w.frames[0]) : [];
}

/** A small line plot: `series[n]` is frame n's values, one line each;
 * `marks`: frames marked by a dashed line (a chain's window boundaries). */
function plot(canvas, series, colors, cursor, suspect, points = false, marks = []) {
  const dpr = Math.min(2, window.devicePixelRatio || 1);
  const w = Math.round((canvas.clientWidth || 480) * dpr);
  const h = Math.round((canvas.clientHeight || 150) * dpr);
  canvas.width = w;
  canvas.height = h;
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = '#101016';
  ctx.fillRect(0, 0, w, h);
  const n = series.length;
  const vals = series.flat().filter((x) => x !== null && Number.isFinite(x));
  let lo = Math.min(0, ...vals);
  let hi = Math.max(0, ...vals);
  if (hi - lo < 1e-9) hi = lo + 1;
  const pad = 24 * dpr;
  const X = (i) => pad + ((w - pad - 6 * dpr) * i) / Math.max(1, n - 1);
  const Y = (v) => h - 14 * dpr - ((h - 22 * dpr) * (v - lo)) / (hi - lo);
  ctx.fillStyle = 'rgba(255,60,60,.25)';
  suspect.forEach((s, i) => s && ctx.fillRect(X(i) - 2 * dpr, 0, 4 * dpr, h));
  ctx.strokeStyle = '#8a8aa0';
  ctx.lineWidth = dpr;
  ctx.setLineDash([3 * dpr, 3 * dpr]);
  for (const m of marks) {
    ctx.beginPath();
    ctx.moveTo(X(m), 0);
    ctx.lineTo(X(m), h);
    ctx.stroke();
  }
  ctx.setLineDash([]);
  ctx.strokeStyle = '#333';
  ctx.beginPath();
  ctx.moveTo(pad, Y(0));
  ctx.lineTo(w, Y(0));
  ctx.stroke();
  ctx.fillStyle = '#889';
  ctx.font = `${10 * dpr}px system-ui, sans-serif`;
  ctx.fillText(hi.toPrecision(3), 2, 10 * dpr);
  ctx.fillText(lo.toPrecision(3), 2, h - 16 * dpr);
  ctx.fillText('frame', w - 34 * dpr, h - 2 * dpr);
  const m = series[0]?.length ?? 0;
  for (let j = 0; j < m; j++) {
    ctx.strokeStyle = colors[j];
    ctx.fillStyle = colors[j];
    ctx.lineWidth = 1.5 * dpr;
    ctx.beginPath();
    let pen = false;
    for (let i = 0; i < n; i++) {
      const v = series[i][j];
      if (v === null || !Number.isFinite(v)) {
        pen = false;
        continue;
      }
      if (pen) ctx.lineTo(X(i), Y(v));
      else ctx.moveTo(X(i), Y(v));
      pen = true;
      if (points) ctx.fillRect(X(i) - 1.5 * dpr, Y(v) - 1.5 * dpr, 3 * dpr, 3 * dpr);
    }
    ctx.stroke();
  }
  ctx.strokeStyle = '#fff';
  ctx.lineWidth = dpr;
  ctx.beginPath();
  ctx.moveTo(X(cursor), 0);
  ctx.lineTo(X(cursor), h);
  ctx.stroke();
}

if (!customElements.get('proxypose-viewer')) customElements.define('proxypose-viewer', ProxyPoseViewer);
