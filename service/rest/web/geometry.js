// seg2reg's equirectangular convention, client side: a port of service/core/geometry/equirect.py (the one
// home of the convention; tests/test_web_editor.py compares these functions with it on the same points).
//   pixel (row i, column j) -> u = ((j + 0.5) / W - 0.5) * 2 pi,  v = ((i + 0.5) / H - 0.5) * pi
//   direction (u, v) -> (x, y, z) = (cos v sin u, cos v cos u, sin v), z down; floor z = +camera height
// Floor-plan points are metres in the paper's axes (camera at the origin). With an applied upright
// alignment the plan is in the levelled frame: p_aligned = R p_input (service/core/geometry/upright.py).
"use strict";

const TAU = 2 * Math.PI;

export function colToU(j, width) { return ((j + 0.5) / width - 0.5) * TAU; }
export function rowToV(i, height) { return ((i + 0.5) / height - 0.5) * Math.PI; }
export function uToCol(u, width) { return (u / TAU + 0.5) * width - 0.5; }
export function vToRow(v, height) { return (v / Math.PI + 0.5) * height - 0.5; }

export function pixelToXyz(row, col, height, width) {
  const u = colToU(col, width), v = rowToV(row, height);
  return [Math.cos(v) * Math.sin(u), Math.cos(v) * Math.cos(u), Math.sin(v)];
}

export function xyzToPixel([x, y, z], height, width) {
  const u = Math.atan2(x, y), v = Math.atan2(z, Math.hypot(x, y));
  return [vToRow(v, height), uToCol(u, width)];
}

// The levelling rotation of an applied alignment, rebuilt from its reported angles as
// service/outputs/edits.py and seg2reg.data.labelled do (gravity_to_rotation: the smallest rotation g -> +z).
export function alignmentRotation(alignment) {
  if (!alignment || !alignment.applied) return null;
  const gx = -Math.sin(alignment.roll_deg * Math.PI / 180), gy = -Math.sin(alignment.pitch_deg * Math.PI / 180);
  const gz = Math.sqrt(Math.max(1 - gx * gx - gy * gy, 0));
  const axis = [gy, -gx, 0]; // g x (0, 0, 1)
  const s = Math.hypot(axis[0], axis[1]), c = gz;
  if (s < 1e-15) return null;
  const k = [axis[0] / s, axis[1] / s, 0];
  const K = [[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]];
  const R = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
  for (let i = 0; i < 3; i++) {
    for (let j = 0; j < 3; j++) {
      let kk = 0;
      for (let m = 0; m < 3; m++) kk += K[i][m] * K[m][j];
      R[i][j] += s * K[i][j] + (1 - c) * kk;
    }
  }
  return R;
}

function rotate(R, p, transpose) {
  if (!R) return p;
  const out = [0, 0, 0];
  for (let i = 0; i < 3; i++) {
    for (let j = 0; j < 3; j++) out[i] += (transpose ? R[j][i] : R[i][j]) * p[j];
  }
  return out;
}

// A point of the (levelled) room frame -> fractional (row, column) of the input panorama.
export function worldToPixel(point, R, height, width) {
  return xyzToPixel(rotate(R, point, true), height, width);
}

// The ray through pixel (row, col) meets the horizontal plane z = planeZ at (x, y); null when it
// points away from the plane.
export function pixelToPlane(row, col, planeZ, R, height, width) {
  const d = rotate(R, pixelToXyz(row, col, height, width), false);
  if (!(d[2] * planeZ > 1e-12)) return null;
  const t = planeZ / d[2];
  return [t * d[0], t * d[1]];
}

// The ray through pixel (row, col) as a levelled direction (x, y, z).
export function pixelToDirection(row, col, R, height, width) {
  return rotate(R, pixelToXyz(row, col, height, width), false);
}

// Distance along the horizontal unit direction (dx, dy) from the origin to the nearest wall, and
// the index of that wall (wall i runs from corner i to corner i + 1); Infinity when none is met.
export function rayHit(dx, dy, polygon) {
  let best = Infinity, wall = -1;
  for (let i = 0; i < polygon.length; i++) {
    const [ax, ay] = polygon[i], [bx, by] = polygon[(i + 1) % polygon.length];
    const ex = bx - ax, ey = by - ay;
    const denom = dx * ey - dy * ex;
    if (Math.abs(denom) < 1e-12) continue;
    const t = (ax * ey - ay * ex) / denom, s = (ax * dy - ay * dx) / denom;
    if (t > 1e-9 && s >= -1e-9 && s <= 1 + 1e-9 && t < best) { best = t; wall = i; }
  }
  return { distance: best, wall };
}

// The boundary where the walls meet the plane z = planeZ, as seen from the camera (one sample per
// azimuth step, the nearest wall only, like service/outputs/overlay.py), as polylines of
// [column, row] in the input panorama, broken at the image seam. Also the wall of every point.
export function boundaryPolylines(polygon, planeZ, R, height, width, samples) {
  const lines = [];
  let line = [], previous = null;
  for (let k = 0; k <= samples; k++) {
    const u = colToU((k % samples) * width / samples, width);
    const dx = Math.sin(u), dy = Math.cos(u);
    const hit = rayHit(dx, dy, polygon);
    if (!isFinite(hit.distance)) { if (line.length > 1) lines.push(line); line = []; previous = null; continue; }
    const [row, col] = worldToPixel([dx * hit.distance, dy * hit.distance, planeZ], R, height, width);
    if (previous !== null && Math.abs(col - previous) > width / 2) { if (line.length > 1) lines.push(line); line = []; }
    line.push([col, row, hit.wall]);
    previous = col;
  }
  if (line.length > 1) lines.push(line);
  return lines;
}

export function signedArea(polygon) {
  let twice = 0;
  for (let i = 0; i < polygon.length; i++) {
    const [ax, ay] = polygon[i], [bx, by] = polygon[(i + 1) % polygon.length];
    twice += ax * by - bx * ay;
  }
  return twice / 2;
}

export function area(polygon) { return Math.abs(signedArea(polygon)); }

export function wallLengths(polygon) {
  return polygon.map(([ax, ay], i) => {
    const [bx, by] = polygon[(i + 1) % polygon.length];
    return Math.hypot(bx - ax, by - ay);
  });
}

function segmentsCross(a, b, c, d) {
  const orient = (p, q, r) => Math.sign((q[0] - p[0]) * (r[1] - p[1]) - (q[1] - p[1]) * (r[0] - p[0]));
  const o1 = orient(a, b, c), o2 = orient(a, b, d), o3 = orient(c, d, a), o4 = orient(c, d, b);
  return o1 !== o2 && o3 !== o4;
}

// No two non-adjacent walls cross, and no two corners coincide.
export function isSimple(polygon) {
  const n = polygon.length;
  if (n < 3) return false;
  for (let i = 0; i < n; i++) {
    for (let j = i + 1; j < n; j++) {
      if (Math.hypot(polygon[i][0] - polygon[j][0], polygon[i][1] - polygon[j][1]) < 1e-6) return false;
      if (j === i + 1 || (i === 0 && j === n - 1)) continue;
      if (segmentsCross(polygon[i], polygon[(i + 1) % n], polygon[j], polygon[(j + 1) % n])) return false;
    }
  }
  return true;
}

export function containsOrigin(polygon) {
  let inside = false;
  for (let i = 0, j = polygon.length - 1; i < polygon.length; j = i++) {
    const [xi, yi] = polygon[i], [xj, yj] = polygon[j];
    if ((yi > 0) !== (yj > 0) && 0 < (xj - xi) * (0 - yi) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

// The room's Manhattan direction: the length-weighted mean wall angle modulo 90 degrees, radians.
export function dominantAngle(polygon) {
  let c = 0, s = 0;
  polygon.forEach(([ax, ay], i) => {
    const [bx, by] = polygon[(i + 1) % polygon.length];
    const length = Math.hypot(bx - ax, by - ay), angle = Math.atan2(by - ay, bx - ax);
    c += length * Math.cos(4 * angle);
    s += length * Math.sin(4 * angle);
  });
  return Math.atan2(s, c) / 4;
}

// Corner `index` moved to `point`, then pulled so that each wall to a neighbour within
// `toleranceDeg` of the room's axes (angle `axis`) becomes parallel to them.
export function snapCorner(polygon, index, point, axis, toleranceDeg) {
  const cos = Math.cos(axis), sin = Math.sin(axis);
  const toRoom = ([x, y]) => [x * cos + y * sin, -x * sin + y * cos];
  const fromRoom = ([x, y]) => [x * cos - y * sin, x * sin + y * cos];
  const n = polygon.length, p = toRoom(point);
  const limit = Math.tan(toleranceDeg * Math.PI / 180);
  const fixed = [null, null];
  for (const neighbour of [polygon[(index + n - 1) % n], polygon[(index + 1) % n]]) {
    const q = toRoom(neighbour), dx = p[0] - q[0], dy = p[1] - q[1];
    if (Math.abs(dy) <= limit * Math.abs(dx) && fixed[1] === null) fixed[1] = q[1];
    else if (Math.abs(dx) <= limit * Math.abs(dy) && fixed[0] === null) fixed[0] = q[0];
  }
  return fromRoom([fixed[0] ?? p[0], fixed[1] ?? p[1]]);
}

// The point of segment a-b nearest p, its parameter t in [0, 1] and its distance.
export function nearestOnSegment(p, a, b) {
  const ex = b[0] - a[0], ey = b[1] - a[1];
  const t = Math.max(0, Math.min(1, ((p[0] - a[0]) * ex + (p[1] - a[1]) * ey) / (ex * ex + ey * ey || 1)));
  const point = [a[0] + t * ex, a[1] + t * ey];
  return { point, t, distance: Math.hypot(p[0] - point[0], p[1] - point[1]) };
}
