/**
 * Where a dataset sits in a workspace's frame. The frame is a CRS (the first dataset's, or the one the
 * workspace's render configuration names) and an origin (real coordinates; the scene's floats are offsets
 * from it). A dataset in the frame's CRS is only shifted. One in another CRS is placed by reprojection
 * (proj4): an affine map fitted by least squares to its bounding box's corners and centre, exact-projected,
 * then used for all of its points (drawing per-point reprojection in a shader is not needed over a local
 * extent). `errorM` is the bound of that approximation: the largest distance between the affine and the
 * exact projection over a 9 × 9 grid of the box (sub-millimetre for a few hundred metres between UTM zones;
 * it grows with the square of the extent). Heights pass unchanged (same vertical datum assumed). Datasets
 * without a usable CRS are placed at their own coordinates, with a note the viewer shows.
 *
 * Framework-free (proj4 only), one home for the viewer (apps/web/src/core/placement.ts re-exports it) and the
 * server's panorama renderer (@vantage/panorama), so both place a dataset the same way.
 */
import proj4 from 'proj4';

/** Real coordinates x, y, z. */
export type Vec3 = [number, number, number];

export interface CrsInfo { epsg?: number; wkt?: string }

export interface Placement {
  /** Dataset local frame (real − dataset origin) → scene frame (real in the frame's CRS − scene origin), 4×4 column-major. */
  matrix: number[];
  /** Real dataset coordinates → real frame coordinates, exactly (proj4 when reprojected). */
  toFrame(p: Vec3): Vec3;
  /** Whether the dataset was reprojected into the frame. */
  reprojected: boolean;
  /** Largest distance (m) between the drawn (affine) placement and the exact reprojection over the dataset's box. */
  errorM: number;
  /** Why the placement may be wrong (no CRS, a CRS proj4 cannot use); null when it is right. */
  note: string | null;
}

/**
 * A proj4 definition of a dataset's CRS, or undefined. UTM zones (WGS 84 326xx / 327xx, ETRS89 258xx) and the
 * three codes proj4 knows are built from their code (the browser has no EPSG database); other CRSs from
 * their WKT when proj4 can parse it.
 */
export function crsDefinition(crs: CrsInfo | null | undefined): string | undefined {
  const e = crs?.epsg;
  if (e === 4326 || e === 4269 || e === 3857) return `EPSG:${e}`;
  if (e && e >= 32601 && e <= 32660) return `+proj=utm +zone=${e - 32600} +datum=WGS84 +units=m +no_defs`;
  if (e && e >= 32701 && e <= 32760) return `+proj=utm +zone=${e - 32700} +south +datum=WGS84 +units=m +no_defs`;
  if (e && e >= 25828 && e <= 25838) return `+proj=utm +zone=${e - 25800} +ellps=GRS80 +towgs84=0,0,0,0,0,0,0 +units=m +no_defs`;
  const wkt = crs?.wkt;
  if (wkt && /^\s*(PROJCS|GEOGCS|PROJCRS|GEOGCRS)/i.test(wkt)) {
    try { proj4(wkt, 'EPSG:4326', [0, 0]); return wkt; } catch { return undefined; }
  }
  return undefined;
}

/** A frame CRS named by a workspace's render configuration (`crs: "EPSG:25832"` or a WKT), or undefined. */
export function crsFromConfig(c: unknown): CrsInfo | undefined {
  if (typeof c !== 'string') return undefined;
  const m = /^EPSG:(\d+)$/i.exec(c.trim());
  return m ? { epsg: Number(m[1]) } : { wkt: c };
}

/**
 * The placement of a dataset (its CRS, origin and box) in a frame (its proj4 definition, undefined: none, and
 * its origin). The same CRS means the same definition text: only shifted.
 */
export function placeDataset(ds: { crs: CrsInfo; origin: Vec3; min: Vec3; max: Vec3 }, frame: { def: string | undefined; origin: Vec3 }): Placement {
  const def = crsDefinition(ds.crs);
  const shift = (note: string | null): Placement => {
    const t = [0, 1, 2].map((i) => ds.origin[i] - frame.origin[i]);
    return { matrix: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, t[0], t[1], t[2], 1], toFrame: (p) => [...p] as Vec3, reprojected: false, errorM: 0, note };
  };
  if (!def) return shift(ds.crs.epsg || ds.crs.wkt ? 'its CRS cannot be used here: placed at its own coordinates' : 'no CRS: placed at its own coordinates');
  if (!frame.def) return shift('the workspace has no CRS: placed at its own coordinates');
  if (def === frame.def) return shift(null);
  let conv: proj4.Converter;
  try { conv = proj4(def, frame.def); } catch (e) { return shift(`reprojection failed (${(e as Error).message}): placed at its own coordinates`); }
  const exact = (x: number, y: number): [number, number] => { const r = conv.forward([x, y]); return [r[0], r[1]]; };
  // Least squares of X = a u + b v + c (u, v relative to the dataset origin; X relative to the scene origin).
  const o = ds.origin, fo = frame.origin;
  const samples: [number, number][] = [];
  for (const fx of [0, 1]) for (const fy of [0, 1]) samples.push([ds.min[0] + fx * (ds.max[0] - ds.min[0]), ds.min[1] + fy * (ds.max[1] - ds.min[1])]);
  samples.push([(ds.min[0] + ds.max[0]) / 2, (ds.min[1] + ds.max[1]) / 2]);
  const rows = samples.map(([x, y]) => ({ u: x - o[0], v: y - o[1], t: exact(x, y) }));
  const fit = (k: 0 | 1) => solve3(rows.map((r) => [r.u, r.v, 1]), rows.map((r) => r.t[k] - fo[k]));
  const [a, b, c] = fit(0), [d, e, f] = fit(1);
  if (![a, b, c, d, e, f].every(Number.isFinite)) return shift('reprojection gave no finite coordinates: placed at its own coordinates');
  let err = 0;
  for (let i = 0; i <= 8; i++) for (let j = 0; j <= 8; j++) {
    const x = ds.min[0] + ((ds.max[0] - ds.min[0]) * i) / 8, y = ds.min[1] + ((ds.max[1] - ds.min[1]) * j) / 8;
    const [X, Y] = exact(x, y), u = x - o[0], v = y - o[1];
    err = Math.max(err, Math.hypot(a * u + b * v + c - (X - fo[0]), d * u + e * v + f - (Y - fo[1])));
  }
  return {
    matrix: [a, d, 0, 0, b, e, 0, 0, 0, 0, 1, 0, c, f, o[2] - fo[2], 1],
    toFrame: (p) => { const [X, Y] = exact(p[0], p[1]); return [X, Y, p[2]]; },
    reprojected: true, errorM: err, note: null,
  };
}

/** Least-squares solution of A x = y for 3 unknowns (normal equations; A has ≥ 3 well-spread rows). */
function solve3(A: number[][], y: number[]): [number, number, number] {
  const N = [[0, 0, 0], [0, 0, 0], [0, 0, 0]], r = [0, 0, 0];
  A.forEach((row, k) => { for (let i = 0; i < 3; i++) { r[i] += row[i] * y[k]; for (let j = 0; j < 3; j++) N[i][j] += row[i] * row[j]; } });
  const det = (m: number[][]) => m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0]) + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
  const D = det(N);
  const col = (i: number) => det(N.map((row, k) => row.map((v, j) => (j === i ? r[k] : v))));
  return [col(0) / D, col(1) / D, col(2) / D];
}

/** a · b for 4×4 column-major matrices. */
export function multiply(a: ArrayLike<number>, b: ArrayLike<number>): number[] {
  const out = new Array<number>(16);
  for (let c = 0; c < 4; c++) for (let r = 0; r < 4; r++) {
    let s = 0;
    for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
    out[c * 4 + r] = s;
  }
  return out;
}

/** The inverse of an affine 4×4 (column-major, last row 0 0 0 1). */
export function invertAffine(m: ArrayLike<number>): number[] {
  const [a, b, c, d, e, f, g, h, i] = [m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]]; // rows of the 3×3
  const A = e * i - f * h, B = -(d * i - f * g), C = d * h - e * g;
  const det = a * A + b * B + c * C;
  const inv = [
    A / det, -(b * i - c * h) / det, (b * f - c * e) / det,
    B / det, (a * i - c * g) / det, -(a * f - c * d) / det,
    C / det, -(a * h - b * g) / det, (a * e - b * d) / det,
  ]; // row-major 3×3
  const t = [m[12], m[13], m[14]];
  const ti = [0, 1, 2].map((r) => -(inv[r * 3] * t[0] + inv[r * 3 + 1] * t[1] + inv[r * 3 + 2] * t[2]));
  return [inv[0], inv[3], inv[6], 0, inv[1], inv[4], inv[7], 0, inv[2], inv[5], inv[8], 0, ti[0], ti[1], ti[2], 1];
}

export function transformPoint(m: ArrayLike<number>, p: ArrayLike<number>): Vec3 {
  return [0, 1, 2].map((r) => m[r] * p[0] + m[4 + r] * p[1] + m[8 + r] * p[2] + m[12 + r]) as Vec3;
}
