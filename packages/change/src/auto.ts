/**
 * One automatic configuration of M3C2 for any input, from the data alone (its point spacing and the
 * height of what stands on it), so that no plan needs per-file parameters and the units of the CRS do not
 * matter (every scale is measured in the data's own units).
 *
 * - spacing d: √(occupied XY area / points) of the sparser epoch (gaps such as water do not count);
 * - cylinder radius R = d·√(30/π): about 30 points of each epoch per cylinder, the sample Lague et al.
 *   ask for a reliable level of detection;
 * - normal radius 2R (the normal scale above the projection scale, as in Lague et al.);
 * - half-length H: the tallest object (the largest height range of a 4R column without its 3 lowest and
 *   3 highest points, both epochs) plus R, at least 4R, so that a new or demolished building is measured over its whole height;
 * - core spacing 2R: one core per voxel of that side, whose result every point of the voxel takes (the
 *   cylinders of neighbouring cores then lie side by side, each an independent measurement; a third of the
 *   cores of spacing R, with the generated scene's changes found as well);
 * - registration error: estimated after the first pass as the robust spread (1.4826 × MAD) of the
 *   distances over all cores, assuming most of the area is stable (`registrationFromDistances`).
 */

import { xyBounds } from './bounds.ts';

export interface M3C2Scales {
  spacing: number;
  cylinderRadius: number;
  normalRadius: number;
  halfLength: number;
  coreSpacing: number;
}

/** Points per cylinder the radius aims at. */
export const POINTS_PER_CYLINDER = 30;

/** Mean XY point spacing over the occupied area (cells of 4× the bbox spacing that hold a point). */
export function pointSpacing(xyz: Float64Array): number {
  const n = Math.floor(xyz.length / 3);
  if (n < 2) return NaN;
  const [x0, y0, x1, y1] = xyBounds(xyz);
  const w = Math.max(x1 - x0, 1e-9), h = Math.max(y1 - y0, 1e-9);
  let c = 4 * Math.sqrt((w * h) / n);
  // Points on a line (or one spot) have no area: their spacing is along the line.
  if (!(c > 0) || Math.min(x1 - x0, y1 - y0) < 1e-9) return Math.max(w, h) / (n - 1);
  while (Math.ceil(w / c + 1) * Math.ceil(h / c + 1) > 1 << 24) c *= 2;
  const nx = Math.floor(w / c) + 1, ny = Math.floor(h / c) + 1;
  const seen = new Uint8Array(nx * ny);
  let occupied = 0;
  for (let i = 0; i < n; i++) {
    const k = Math.floor((xyz[3 * i] - x0) / c) + nx * Math.floor((xyz[3 * i + 1] - y0) / c);
    if (!seen[k]) { seen[k] = 1; occupied++; }
  }
  return Math.sqrt((occupied * c * c) / n);
}

/** Points trimmed from each end of a column, plus one. */
const K = 4;

/**
 * Height of the tallest object: over XY columns of `cell`, the range of z without the K − 1 = 3 lowest and
 * highest points (stray noise returns far above or below do not count), the largest over both epochs and
 * columns of at least 10 points. One pass, keeping the K lowest and K highest z of each column.
 */
export function objectHeight(epochs: Float64Array[], cell: number): number {
  let best = 0;
  for (const e of epochs) {
    const n = Math.floor(e.length / 3);
    if (!n) continue;
    const [x0, y0, x1, y1] = xyBounds(e);
    let c = cell;
    while ((Math.floor((x1 - x0) / c) + 1) * (Math.floor((y1 - y0) / c) + 1) > 1 << 24) c *= 2;
    const nx = Math.floor((x1 - x0) / c) + 1, cells = nx * (Math.floor((y1 - y0) / c) + 1);
    const count = new Uint32Array(cells);
    // The K lowest (ascending) and K highest (descending) z of each column.
    const lo = new Float64Array(K * cells).fill(Infinity), hi = new Float64Array(K * cells).fill(-Infinity);
    for (let i = 0; i < n; i++) {
      const k = Math.floor((e[3 * i] - x0) / c) + nx * Math.floor((e[3 * i + 1] - y0) / c);
      const z = e[3 * i + 2], b = K * k;
      count[k]++;
      if (z < lo[b + K - 1]) { let j = b + K - 1; while (j > b && lo[j - 1] > z) { lo[j] = lo[j - 1]; j--; } lo[j] = z; }
      if (z > hi[b + K - 1]) { let j = b + K - 1; while (j > b && hi[j - 1] < z) { hi[j] = hi[j - 1]; j--; } hi[j] = z; }
    }
    for (let k = 0; k < cells; k++) if (count[k] >= 10 && hi[K * k + K - 1] - lo[K * k + K - 1] > best) best = hi[K * k + K - 1] - lo[K * k + K - 1];
  }
  return best;
}

/** The automatic scales of two epochs (interleaved xyz). */
export function autoScales(epoch1: Float64Array, epoch2: Float64Array): M3C2Scales {
  const d = Math.max(pointSpacing(epoch1), pointSpacing(epoch2));
  return scalesOf(d, objectHeight([epoch1, epoch2], 4 * cylinderRadiusOf(d)));
}

/** The cylinder radius for the spacing d of the sparser epoch (its object heights are measured in 4R columns). */
export function cylinderRadiusOf(d: number): number {
  if (!(d > 0)) throw new RangeError('the epochs have too few points (or all at one spot) to derive a point spacing');
  return d * Math.sqrt(POINTS_PER_CYLINDER / Math.PI);
}

/**
 * The scales from the spacing d of the sparser epoch and the tallest object h (`objectHeight` at 4R columns):
 * what `autoScales` computes, for callers that measure the epochs apart (on two threads).
 */
export function scalesOf(d: number, h: number): M3C2Scales {
  const R = cylinderRadiusOf(d);
  return { spacing: d, cylinderRadius: R, normalRadius: 2 * R, halfLength: Math.max(4 * R, h + R), coreSpacing: 2 * R };
}

/**
 * Registration error from the distances of all cores (NaN ones left out): 1.4826 × the median absolute
 * deviation from their median, the standard deviation of a normal distribution with that MAD. It holds
 * the misregistration and the noise of stable surfaces; changed areas are outliers and barely move it.
 */
export function registrationFromDistances(distance: ArrayLike<number>): number {
  const v: number[] = [];
  for (let i = 0; i < distance.length; i++) if (Number.isFinite(distance[i])) v.push(distance[i]);
  if (v.length < 2) return 0;
  const f = Float64Array.from(v).sort();
  const med = f[f.length >> 1];
  for (let i = 0; i < f.length; i++) f[i] = Math.abs(f[i] - med);
  f.sort();
  return 1.4826 * f[f.length >> 1];
}
