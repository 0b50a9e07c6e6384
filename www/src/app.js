// The upload page: drop zones around one <proxypose-viewer>, URL parameters
// (?src=URL&query=U,V&fov-deg=D) that start it solving, and the service
// worker that makes the page work offline.

const viewer = document.getElementById('viewer');
const message = document.getElementById('message');
const say = (text, error = false) => {
  message.textContent = text;
  message.classList.toggle('error', error);
};

const params = new URLSearchParams(location.search);
for (const name of ['query', 'fov-deg', 'focal-px']) if (params.has(name)) viewer.setAttribute(name, params.get(name));
if (params.has('src')) viewer.setAttribute('src', params.get('src'));

let source = null;

const isVideo = (f) => f.type.startsWith('video/') || /\.(mp4|m4v|mov|webm|mkv)$/i.test(f.name);
const isJson = (f) => f.type === 'application/json' || /\.json$/i.test(f.name);
const isNpz = (f) => /\.npz$/i.test(f.name);

// A long video's windows manifest (`proxypose generate --frames N` writes
// it beside the window proxies); the solver checks it.
const WINDOWS_FORMAT = 'proxypose.windows/1';

async function takeProxies(files) {
  const list = [...files];
  const videos = list.filter(isVideo);
  const json = list.filter(isJson);
  const npz = list.filter(isNpz);
  const other = list.filter((f) => !isVideo(f) && !isJson(f) && !isNpz(f));
  if (other.length) say(`Cannot read ${other.map((f) => f.name).join(', ')}: not a video (MP4/WebM), a windows.json, a gt.json or a depth .npz.`, true);
  else say('');
  let manifest = null;
  for (const f of json) {
    let doc;
    try {
      doc = JSON.parse(await f.text());
    } catch (e) {
      say(`${f.name}: not a JSON file (${e.message}).`, true);
      return;
    }
    if (doc?.format === WINDOWS_FORMAT) {
      if (manifest) {
        say(`${f.name}: a second windows manifest (${manifest.name} was dropped too); drop one long video's windows at a time.`, true);
        return;
      }
      manifest = { manifest: doc, name: f.name };
      continue;
    }
    if (!Array.isArray(doc?.frames) || !doc?.intrinsics) {
      say(`${f.name}: not a ground-truth file (no "frames" and "intrinsics") nor a ${WINDOWS_FORMAT} manifest.`, true);
      continue;
    }
    viewer.setGroundTruth(doc);
  }
  if (manifest && !videos.length) {
    say(`${manifest.name}: drop the window proxies it names together with it.`, true);
    return;
  }
  // A depth map is of one video, as `proxypose track --depth` takes it.
  if (npz.length > 1 || (npz.length && (videos.length !== 1 || manifest))) {
    say(`${npz.map((f) => f.name).join(', ')}: drop one depth .npz with the one proxy video it is of.`, true);
    return;
  }
  const chain = manifest ?? (videos.length > 1 && document.getElementById('chain-windows').checked ? true : null);
  // A chain is in its own cameras (or the settings'), not a query marked
  // on a source video.
  if (videos.length) viewer.solveFiles(videos, chain ? { chain } : { source, depth: npz[0] ?? null });
}

async function takeSource(files) {
  const [f] = files;
  if (!f) return;
  if (!isVideo(f)) {
    say(`Cannot read ${f.name}: not a video (MP4/WebM).`, true);
    return;
  }
  try {
    const r = await viewer.firstFrame(f);
    source = { file: f, width: r.width, height: r.height, bitmap: r.bitmap };
    const c = document.getElementById('source-frame');
    c.width = r.width;
    c.height = r.height;
    drawPoints();
    document.querySelector('.source-panel').classList.remove('hidden');
    say(`Source ${f.name} (${r.width}×${r.height}): click the marked pixel on its first frame.`);
  } catch (e) {
    say(e.message, true);
  }
}

// The points marked on the source, in the released annotator's format
// (points.json): groups of query pixels, one group a rigid surface. The
// solver reads and writes the file; the page keeps the document.
let points = { frame_index: 0, groups: {} };
let group = 0;
const groupName = (k) => `group_${k}`;
const sourceFrame = document.getElementById('source-frame');

function drawPoints() {
  if (!source) return;
  const ctx = sourceFrame.getContext('2d');
  ctx.drawImage(source.bitmap, 0, 0);
  const colours = ['#ff0', '#0ff', '#f0f', '#0f0', '#f80', '#08f'];
  const names = Object.keys(points.groups);
  names.forEach((name, g) => {
    ctx.strokeStyle = colours[g % colours.length];
    ctx.lineWidth = Math.max(2, sourceFrame.width / 200);
    for (const [u, v] of points.groups[name]) {
      ctx.beginPath();
      ctx.arc(u + 0.5, v + 0.5, sourceFrame.width / 60, 0, 2 * Math.PI);
      ctx.stroke();
    }
  });
  const list = names.map((n) => `${n}: ${points.groups[n].map(([u, v]) => `(${u}, ${v})`).join(' ')}`);
  document.getElementById('points-list').textContent = list.length ? list.join('; ') : 'points: none';
}

async function markQuery([u, v]) {
  const fov = Number(document.getElementById('crop-fov').value) || 45;
  await viewer.setSourceQuery(source.width, source.height, u, v, { fov_deg: fov });
}

sourceFrame.addEventListener('click', async (e) => {
  if (!source) return;
  const c = e.currentTarget;
  const r = c.getBoundingClientRect();
  // The pixel under the pointer, as the annotator (OpenCV's mouse events)
  // records it: whole pixels, centres at integers.
  const u = Math.min(c.width - 1, Math.max(0, Math.floor(((e.clientX - r.left) / r.width) * c.width)));
  const v = Math.min(c.height - 1, Math.max(0, Math.floor(((e.clientY - r.top) / r.height) * c.height)));
  (points.groups[groupName(group)] ??= []).push([u, v]);
  drawPoints();
  try {
    await markQuery([u, v]);
    say(`Query (${u}, ${v}) on the source, ${groupName(group)}.`);
  } catch (err) {
    say(err.message, true);
  }
});

document.getElementById('points-group').addEventListener('click', () => {
  if ((points.groups[groupName(group)] ?? []).length) group += 1;
  say(`The next click starts ${groupName(group)}.`);
});
document.getElementById('points-clear').addEventListener('click', () => {
  points = { frame_index: 0, groups: {} };
  group = 0;
  drawPoints();
});
document.getElementById('points-save').addEventListener('click', async () => {
  try {
    if (!Object.keys(points.groups).length) throw new Error('no points to save: click the marked pixels on the source first');
    const doc = { ...points, video_path: source?.file.name };
    const text = await viewer.pointsJson(doc);
    const a = document.createElement('a');
    a.href = URL.createObjectURL(new Blob([text], { type: 'application/json' }));
    a.download = 'points.json';
    a.click();
    setTimeout(() => URL.revokeObjectURL(a.href), 10000);
  } catch (err) {
    say(err.message, true);
  }
});
document.getElementById('points-input').addEventListener('change', async (e) => {
  const [f] = e.target.files;
  e.target.value = '';
  if (!f) return;
  try {
    const doc = await viewer.readPoints(await f.text(), source?.width ?? 0, source?.height ?? 0);
    points = { frame_index: doc.frame_index, groups: doc.groups };
    const names = Object.keys(points.groups);
    group = names.length ? Math.max(...names.map((n) => Number(/^group_(\d+)$/.exec(n)?.[1] ?? 0))) + 1 : 0;
    drawPoints();
    const first = points.groups[names[0]][0];
    if (source) await markQuery(first);
    const n = names.reduce((k, g) => k + points.groups[g].length, 0);
    say(`${f.name}: ${n} point(s) in ${names.length} group(s)${source ? `; query (${first[0]}, ${first[1]})` : '; drop the source video to see them'}.`);
  } catch (err) {
    say(`${f.name}: ${err.message}`, true);
  }
});

function dropZone(el, take) {
  el.addEventListener('dragover', (e) => {
    e.preventDefault();
    el.classList.add('over');
  });
  el.addEventListener('dragleave', () => el.classList.remove('over'));
  el.addEventListener('drop', (e) => {
    e.preventDefault();
    el.classList.remove('over');
    take(e.dataTransfer.files);
  });
  el.querySelector('input').addEventListener('change', (e) => take(e.target.files));
}
dropZone(document.getElementById('proxy-drop'), takeProxies);
dropZone(document.getElementById('source-drop'), takeSource);
viewer.addEventListener('solve-error', (e) => say(e.detail, true));

if ('serviceWorker' in navigator && !params.has('no-sw')) {
  navigator.serviceWorker.register('sw.js').catch((e) => console.warn('offline mode unavailable:', e));
}
