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

async function takeProxies(files) {
  const list = [...files];
  const videos = list.filter(isVideo);
  const json = list.filter(isJson);
  const other = list.filter((f) => !isVideo(f) && !isJson(f));
  if (other.length) say(`Cannot read ${other.map((f) => f.name).join(', ')}: not a video (MP4/WebM) or a gt.json.`, true);
  else say('');
  for (const f of json) {
    try {
      const gt = JSON.parse(await f.text());
      if (!Array.isArray(gt.frames) || !gt.intrinsics) throw new Error('no "frames" and "intrinsics"');
      viewer.setGroundTruth(gt);
    } catch (e) {
      say(`${f.name}: not a ground-truth file (${e.message}).`, true);
    }
  }
  if (videos.length) viewer.solveFiles(videos, { source });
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
    source = { file: f, width: r.width, height: r.height };
    const c = document.getElementById('source-frame');
    c.width = r.width;
    c.height = r.height;
    c.getContext('2d').drawImage(r.bitmap, 0, 0);
    document.querySelector('.source-panel').classList.remove('hidden');
    say(`Source ${f.name} (${r.width}×${r.height}): click the marked pixel on its first frame.`);
  } catch (e) {
    say(e.message, true);
  }
}

document.getElementById('source-frame').addEventListener('click', async (e) => {
  if (!source) return;
  const c = e.currentTarget;
  const r = c.getBoundingClientRect();
  const u = ((e.clientX - r.left) / r.width) * c.width - 0.5;
  const v = ((e.clientY - r.top) / r.height) * c.height - 0.5;
  const ctx = c.getContext('2d');
  ctx.strokeStyle = '#ff0';
  ctx.lineWidth = Math.max(2, c.width / 200);
  ctx.beginPath();
  ctx.arc(u, v, c.width / 60, 0, 2 * Math.PI);
  ctx.stroke();
  try {
    const fov = Number(document.getElementById('source-fov').value) || 45;
    await viewer.setSourceQuery(source.width, source.height, u, v, fov);
    say(`Query (${u.toFixed(1)}, ${v.toFixed(1)}) on the source.`);
  } catch (err) {
    say(err.message, true);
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
