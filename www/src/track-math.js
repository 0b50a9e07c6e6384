// Small pose helpers for drawing. The solver does the geometry that matters
// and writes the track files (trackJson, trackCsv, trackTum in the worker);
// these only turn its output into pixels and plots.

/** Row-major 3x3 times vector. */
export function rotate(R, v) {
  return [
    R[0][0] * v[0] + R[0][1] * v[1] + R[0][2] * v[2],
    R[1][0] * v[0] + R[1][1] * v[1] + R[1][2] * v[2],
    R[2][0] * v[0] + R[2][1] * v[1] + R[2][2] * v[2],
  ];
}

/** A * B^T for row-major 3x3. */
export function mulT(A, B) {
  const out = [[0, 0, 0], [0, 0, 0], [0, 0, 0]];
  for (let i = 0; i < 3; i++)
    for (let j = 0; j < 3; j++) out[i][j] = A[i][0] * B[j][0] + A[i][1] * B[j][1] + A[i][2] * B[j][2];
  return out;
}

/** Axis-angle vector (radians) of a rotation matrix. */
export function logSO3(R) {
  const c = Math.min(1, Math.max(-1, (R[0][0] + R[1][1] + R[2][2] - 1) / 2));
  const theta = Math.acos(c);
  const w = [R[2][1] - R[1][2], R[0][2] - R[2][0], R[1][0] - R[0][1]];
  if (theta < 1e-9) return [w[0] / 2, w[1] / 2, w[2] / 2];
  if (Math.PI - theta < 1e-6) {
    // Near pi the antisymmetric part vanishes: take the axis from the diagonal.
    const d = [R[0][0], R[1][1], R[2][2]];
    const i = d.indexOf(Math.max(...d));
    const axis = [0, 0, 0];
    axis[i] = Math.sqrt(Math.max(0, (d[i] + 1) / 2));
    for (let j = 0; j < 3; j++) if (j !== i) axis[j] = (R[i][j] + R[j][i]) / (4 * axis[i]);
    return axis.map((a) => a * theta);
  }
  const k = theta / (2 * Math.sin(theta));
  return w.map((x) => x * k);
}

/** The camera that maps a track's poses to its video's pixels. */
export function videoCamera(track) {
  const k = track.intrinsics;
  const r = track.registration_px ?? [0, 0];
  return { fx: k.fx, fy: k.fy, cx: k.cx + r[0], cy: k.cy + r[1] };
}

export function project(k, X) {
  return [k.fx * (X[0] / X[2]) + k.cx, k.fy * (X[1] / X[2]) + k.cy];
}

/** The twelve edges of the track's cube at pose (R, t), as pairs of camera
 * points, each with whether a face next to it faces the camera. The cube
 * is the convention's box (centred at its origin, faces perpendicular to
 * the axes, edge `edge`), so this needs neither the solver's vertex
 * numbering nor its palette: a page that only shows a finished track draws
 * it without loading the solver (whose `faces()`/`unitVertices()` the
 * detected quads and the 3D view use). */
export function cubeEdges(R, t, edge) {
  const h = edge / 2;
  const point = (s) => {
    const p = rotate(R, s.map((x) => x * h));
    return [p[0] + t[0], p[1] + t[1], p[2] + t[2]];
  };
  // A face (axis a, side s) faces the camera when its outward normal points
  // towards the camera centre: n · (face centre) < 0.
  const facing = (a, s) => {
    const d = [0, 0, 0];
    d[a] = s;
    const n = rotate(R, d);
    const c = point(d);
    return n[0] * c[0] + n[1] * c[1] + n[2] * c[2] < 0;
  };
  const edges = [];
  for (let a = 0; a < 3; a++) {
    const [b, c] = [0, 1, 2].filter((x) => x !== a);
    for (const sb of [-1, 1]) {
      for (const sc of [-1, 1]) {
        const s0 = [0, 0, 0];
        s0[b] = sb;
        s0[c] = sc;
        const s1 = [...s0];
        s0[a] = -1;
        s1[a] = 1;
        edges.push({ from: point(s0), to: point(s1), visible: facing(b, sb) || facing(c, sc) });
      }
    }
  }
  return edges;
}

/** Reads a `proxypose.track/1` document for display: only what drawing
 * needs (intrinsics, cube edge, per-frame R and t) is checked, and a
 * malformed file is refused naming what is wrong. The solver's own reader
 * (TrackFile and its validate) stays the one full check: it runs whenever the
 * track goes back to the solver (re-solving, downloads, metrics); a page
 * that only shows the track should not load the solver for that. */
export function readTrack(doc, name) {
  const bad = (why) => new Error(`${name}: not a proxypose.track/1 file: ${why}`);
  const num = (x) => typeof x === 'number' && Number.isFinite(x);
  if (!doc || typeof doc !== 'object') throw bad('not a JSON object');
  if (doc.format !== 'proxypose.track/1') throw bad(`"format" is ${JSON.stringify(doc.format)}`);
  const k = doc.intrinsics;
  if (!k || !['fx', 'fy', 'cx', 'cy', 'width', 'height'].every((f) => num(k[f]))) throw bad('"intrinsics" needs fx, fy, cx, cy, width, height');
  if (!(num(doc.cube_edge) && doc.cube_edge > 0)) throw bad('"cube_edge" must be a positive number');
  // Lengths are shown in the track's units, so one the page cannot name
  // is refused rather than drawn as if it were scene units.
  if (doc.units !== undefined && doc.units !== 'm') throw bad(`"units" is ${JSON.stringify(doc.units)} (only "m" is known)`);
  if (!Array.isArray(doc.frames) || !doc.frames.length) throw bad('"frames" must be a non-empty list');
  doc.frames.forEach((f, i) => {
    const ok = f && Array.isArray(f.R) && f.R.length === 3 && f.R.every((r) => Array.isArray(r) && r.length === 3 && r.every(num))
      && Array.isArray(f.t) && f.t.length === 3 && f.t.every(num);
    if (!ok) throw bad(`frame ${i + 1} needs "R" (3×3) and "t" (3 numbers)`);
  });
  return doc;
}

/** Whether a track's lengths are metres (`units` "m": a depth map set the
 * scale, docs/depth.md) rather than scene units (frame 1 at depth 1, shown
 * as mm by taking that depth as 1 m; docs/conventions.md#units). */
export const isMetric = (track) => track?.units === 'm';
