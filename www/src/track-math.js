// Small pose helpers for drawing and export. The solver does the geometry
// that matters; these only turn its output into pixels, plots and files.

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

/** Unit quaternion [x, y, z, w] of a rotation matrix (w >= 0). */
export function quaternion(R) {
  const tr = R[0][0] + R[1][1] + R[2][2];
  let q;
  if (tr > 0) {
    const s = Math.sqrt(tr + 1) * 2;
    q = [(R[2][1] - R[1][2]) / s, (R[0][2] - R[2][0]) / s, (R[1][0] - R[0][1]) / s, s / 4];
  } else if (R[0][0] > R[1][1] && R[0][0] > R[2][2]) {
    const s = Math.sqrt(1 + R[0][0] - R[1][1] - R[2][2]) * 2;
    q = [s / 4, (R[0][1] + R[1][0]) / s, (R[0][2] + R[2][0]) / s, (R[2][1] - R[1][2]) / s];
  } else if (R[1][1] > R[2][2]) {
    const s = Math.sqrt(1 + R[1][1] - R[0][0] - R[2][2]) * 2;
    q = [(R[0][1] + R[1][0]) / s, s / 4, (R[1][2] + R[2][1]) / s, (R[0][2] - R[2][0]) / s];
  } else {
    const s = Math.sqrt(1 + R[2][2] - R[0][0] - R[1][1]) * 2;
    q = [(R[0][2] + R[2][0]) / s, (R[1][2] + R[2][1]) / s, s / 4, (R[1][0] - R[0][1]) / s];
  }
  const n = Math.hypot(...q) * (q[3] < 0 ? -1 : 1);
  return q.map((x) => x / n);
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

const fmt = (x) => (x === null || x === undefined || Number.isNaN(x) ? '' : String(x));

/** One row a frame: index, time, status, pose (translation, quaternion, R). */
export function trackToCsv(track, fps = 24) {
  const head = ['frame', 'time_s', 'status', 'faces', 'rms_px', 'suspect', 'tx', 'ty', 'tz', 'qx', 'qy', 'qz', 'qw',
    'r00', 'r01', 'r02', 'r10', 'r11', 'r12', 'r20', 'r21', 'r22'];
  const rows = [head.join(',')];
  for (const f of track.frames) {
    const q = quaternion(f.R);
    rows.push([f.index, (f.index / fps).toFixed(6), f.status, f.faces, fmt(f.rms_px), f.suspect ? 1 : 0,
      ...f.t, ...q, ...f.R.flat()].join(','));
  }
  return rows.join('\n') + '\n';
}

/** TUM trajectory format: `timestamp tx ty tz qx qy qz qw`, the cube's pose
 * in the camera frame (X_cam = R X_cube + t), timestamps from the frame rate. */
export function trackToTum(track, fps = 24) {
  const lines = ['# proxypose cube pose in the camera frame: timestamp tx ty tz qx qy qz qw'];
  for (const f of track.frames) {
    const q = quaternion(f.R);
    lines.push([(f.index / fps).toFixed(6), ...f.t, ...q].join(' '));
  }
  return lines.join('\n') + '\n';
}
