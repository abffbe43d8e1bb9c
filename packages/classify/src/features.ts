/**
 * Local eigen-features at an adaptive neighbourhood size (Weinmann et al. 2015): the covariance of the k
 * nearest points is computed for a few k, and each point keeps the k whose normalised eigenvalues have the
 * smallest Shannon entropy ("eigen-entropy"): the neighbourhood that looks most like one shape (line, plane
 * or volume). A plane's entropy falls as k grows (its noise λ0 stays, its extent λ1, λ2 grows), until the
 * neighbourhood reaches past an edge or ridge and λ0 jumps: so flat roofs take a large k, ridges and edges a
 * small one, and crowns whichever k shows their volume most clearly.
 */

/** The neighbourhood sizes tried (points, the query included): one kNN pass each. */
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

/** Per-scale kernel output for n points: what `normals` of the kernels returns for one k. */
export interface ScaleResult {
  eigenvalues: Float32Array;
  normals: Float32Array;
  kth: Float32Array;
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
 * Selects each point's scale from the kernel results of every FEATURE_SCALES entry (same point order).
 * Points whose eigenvalues are not finite at a scale (too few neighbours) never select it; a point with no
 * usable scale gets NaN features (the classifier treats it as unknown shape).
 */
export function selectScales(perScale: readonly ScaleResult[]): PointFeatures {
  if (perScale.length !== FEATURE_SCALES.length) throw new Error(`expected ${FEATURE_SCALES.length} scales, got ${perScale.length}`);
  const n = perScale[0].kth.length;
  const lambda = new Float32Array(3 * n).fill(NaN), normal = new Float32Array(3 * n).fill(NaN);
  const scale = new Uint8Array(n), spacing = new Float32Array(n);
  for (let i = 0; i < n; i++) {
    let best = -1, bestE = Infinity;
    for (let s = 0; s < perScale.length; s++) {
      const ev = perScale[s].eigenvalues;
      const l0 = ev[3 * i], l1 = ev[3 * i + 1], l2 = ev[3 * i + 2];
      if (!(Number.isFinite(l0) && Number.isFinite(l1) && Number.isFinite(l2))) continue;
      // Strictly smaller: ties keep the smaller k (the more local answer).
      const e = eigenEntropy(l0, l1, l2);
      if (e < bestE) { bestE = e; best = s; }
    }
    const k0 = perScale[0].kth[i];
    spacing[i] = Number.isFinite(k0) ? k0 : Infinity;
    if (best < 0) continue;
    scale[i] = best;
    const r = perScale[best];
    for (let a = 0; a < 3; a++) { lambda[3 * i + a] = r.eigenvalues[3 * i + a]; normal[3 * i + a] = r.normals[3 * i + a]; }
  }
  return { lambda, normal, scale, spacing };
}

/**
 * Smallest eigenvalue of a symmetric 3×3 matrix [a00 a01 a02 a11 a12 a22] (closed form, trigonometric:
 * Smith 1961), for plane fits of whole segments.
 */
export function smallestEigenvalue(a00: number, a01: number, a02: number, a11: number, a12: number, a22: number): number {
  const p1 = a01 * a01 + a02 * a02 + a12 * a12;
  const q = (a00 + a11 + a22) / 3;
  if (p1 <= 1e-30 * (q * q + 1e-300)) return Math.min(a00, a11, a22);
  const b00 = a00 - q, b11 = a11 - q, b22 = a22 - q;
  const p2 = b00 * b00 + b11 * b11 + b22 * b22 + 2 * p1;
  const p = Math.sqrt(p2 / 6);
  const det = b00 * (b11 * b22 - a12 * a12) - a01 * (a01 * b22 - a12 * a02) + a02 * (a01 * a12 - b11 * a02);
  const r = Math.max(-1, Math.min(1, det / (2 * p * p * p)));
  const phi = Math.acos(r) / 3;
  // Eigenvalues q + 2p cos(phi + 2πk/3); k = 1 gives the smallest.
  return q + 2 * p * Math.cos(phi + (2 * Math.PI) / 3);
}
