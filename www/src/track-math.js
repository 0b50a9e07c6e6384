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
