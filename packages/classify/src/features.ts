/**
 * Local eigen-features at an adaptive neighbourhood size (Weinmann et al. 2015): the covariance of the k
 * nearest points is computed for a few k, and each point keeps the k whose normalised eigenvalues have the
 * smallest Shannon entropy ("eigen-entropy"): the neighbourhood that looks most like one shape (line, plane
 * or volume). A plane's entropy falls as k grows (its noise λ0 stays, its extent λ1, λ2 grows), until the
 * neighbourhood reaches past an edge or ridge and λ0 jumps: so flat roofs take a large k, ridges and edges a
 * small one, and crowns whichever k shows their volume most clearly.
 */

/** The neighbourhood sizes tried (points, the query included); one kNN search of the largest serves all. */
export const FEATURE_SCALES: readonly number[] = [10, 20, 40];

/**
 * What the classifier needs of each point's neighbourhood, for n points (typed arrays, n or 3n long).
 * Eigenvalues are ascending (λ0 ≤ λ1 ≤ λ2, covariance of coordinates: units²).
 */
export interface PointFeatures {
  /** 3n eigenvalues of the selected scale. */
  lambda: Float32Array;
  /** 3n unit normals (eigenvector of λ0) of the selected scale; sign arbitrary. */
  normal: Float32Array;
  /** Index into FEATURE_SCALES of the selected scale. */
  scale: Uint8Array;
  /**
   * Distance to the FEATURE_SCALES[0]-th nearest point (the query included): the local point spacing that
   * sets how far a point's neighbours reach in region growing. +Infinity where fewer points exist.
   */
  spacing: Float32Array;
}

/** Shannon entropy of the normalised eigenvalues (ln 3 for a sphere, ln 2 for a plane, 0 for a line). */
export function eigenEntropy(l0: number, l1: number, l2: number): number {
  const s = Math.max(0, l0) + Math.max(0, l1) + Math.max(0, l2);
  if (!(s > 0)) return Infinity;
  let e = 0;
  for (const l of [l0, l1, l2]) {
    const p = Math.max(0, l) / s;
    if (p > 1e-12) e -= p * Math.log(p);
  }
  return e;
}

/**
 * The kernels' multi-scale PCA of n points (`eigenScales` with ks = FEATURE_SCALES): for point i and scale
 * s, eigenvalues and normal at 3·(i·S + s), the distance of the ks[s]-th nearest point at i·S + s.
 */
export interface ScaleResults {
  eigenvalues: Float32Array;
  normals: Float32Array;
  kthAll: Float32Array;
}

/**
 * Selects each point's scale from the kernels' results at every FEATURE_SCALES entry. Points whose
 * eigenvalues are not finite at a scale (too few neighbours) never select it; a point with no usable scale
 * gets NaN features (the classifier then treats it as of unknown shape).
 */
export function selectScales(r: ScaleResults): PointFeatures {
  const S = FEATURE_SCALES.length;
  const n = Math.floor(r.kthAll.length / S);
  if (r.eigenvalues.length !== 3 * n * S || r.normals.length !== 3 * n * S) throw new Error(`expected ${S} scales of ${n} points`);
  const lambda = new Float32Array(3 * n).fill(NaN), normal = new Float32Array(3 * n).fill(NaN);
  const scale = new Uint8Array(n), spacing = new Float32Array(n);
  const ev = r.eigenvalues, nv = r.normals;
  for (let i = 0; i < n; i++) {
    let best = -1, bestE = Infinity;
    for (let s = 0; s < S; s++) {
      const o = 3 * (i * S + s);
      const l0 = ev[o], l1 = ev[o + 1], l2 = ev[o + 2];
      if (!(Number.isFinite(l0) && Number.isFinite(l1) && Number.isFinite(l2))) continue;
      // Strictly smaller: ties keep the smaller k (the more local answer).
      const e = eigenEntropy(l0, l1, l2);
      if (e < bestE) { bestE = e; best = s; }
    }
    const k0 = r.kthAll[i * S];
    spacing[i] = Number.isFinite(k0) ? k0 : Infinity;
    if (best < 0) continue;
    scale[i] = best;
    const o = 3 * (i * S + best);
    for (let a = 0; a < 3; a++) { lambda[3 * i + a] = ev[o + a]; normal[3 * i + a] = nv[o + a]; }
  }
  return { lambda, normal, scale, spacing };
}

/**
 * Eigenvalues, ascending, of a symmetric 3×3 matrix [a00 a01 a02 a11 a12 a22] (closed form, trigonometric:
 * Smith 1961), for plane fits of whole segments.
 */
export function eigenvalues3(a00: number, a01: number, a02: number, a11: number, a12: number, a22: number): [number, number, number] {
  const p1 = a01 * a01 + a02 * a02 + a12 * a12;
  const q = (a00 + a11 + a22) / 3;
  if (p1 <= 1e-30 * (q * q + 1e-300)) {
    const d = [a00, a11, a22].sort((x, y) => x - y);
    return [d[0], d[1], d[2]];
  }
  const b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
  const p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1;
  const p = Math.sqrt(p2 / 6);
  const det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
  const r = Math.max(-1, Math.min(1, det / (2 * p * p * p)));
  const phi = Math.acos(r) / 3;
  // q + 2p cos(phi + 2πk/3): k = 0 the largest, k = 1 the smallest, the middle one from the trace.
  const hi = q + 2 * p * Math.cos(phi), lo = q + 2 * p * Math.cos(phi + (2 * Math.PI) / 3);
  return [lo, 3 * q - hi - lo, hi];
}
