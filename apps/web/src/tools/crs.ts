/**
 * Between the workspace frame and a dataset's own CRS, for what the tools send to the API (export boxes and
 * polygons are read in the dataset's CRS) and show (a point's label names the dataset's coordinates).
 *
 * A placement only goes forward (dataset → frame: proj4, exact). Its inverse here is Newton's method on that
 * forward map, the affine placement matrix's 2 × 2 as the Jacobian, started from the dataset's box centre: the
 * affine is within millimetres of the projection over the data, so each step gains several digits and the
 * answer is the forward map's own inverse (its round trip is sub-micrometre), not the affine's approximation.
 * Heights pass unchanged, as in the placement.
 */
import type { Vec3 } from '../api.ts';
import type { Placement } from '../core/placement.ts';

export type Forward = Pick<Placement, 'matrix' | 'toFrame' | 'reprojected'>;

/** One dataset's way back from the frame: `anchor` is a point of the dataset (its box centre), in its CRS. */
export interface Inverse { fromFrame(p: Vec3): Vec3; reprojected: boolean }

/** A dataset in the frame's CRS. */
export const SAME_CRS: Inverse = { fromFrame: (p) => [p[0], p[1], p[2]], reprojected: false };

export function inverseOf(pl: Forward, anchor: Vec3): Inverse {
  // Shifted or placed at its own coordinates: the real coordinates are the same numbers in both.
  if (!pl.reprojected) return SAME_CRS;
  const m = pl.matrix;
  const [a, b, d, e] = [m[0], m[4], m[1], m[5]]; // X = a u + b v + c, Y = d u + e v + f
  const det = a * e - b * d;
  const step = (dx: number, dy: number): [number, number] => [(e * dx - b * dy) / det, (a * dy - d * dx) / det];
  const fromFrame = (p: Vec3): Vec3 => {
    let q: [number, number] = [anchor[0], anchor[1]];
    for (let k = 0; k < 8; k++) {
      const f = pl.toFrame([q[0], q[1], p[2]]);
      const [du, dv] = step(p[0] - f[0], p[1] - f[1]);
      q = [q[0] + du, q[1] + dv];
      if (Math.abs(du) + Math.abs(dv) < 1e-9) break;
    }
    return [q[0], q[1], p[2]];
  };
  return { fromFrame, reprojected: true };
}

/**
 * A box of the workspace frame as a region of the dataset's CRS: the same box when the dataset is in the
 * frame's CRS; otherwise its outline (each side cut in `steps`, a straight side in one CRS being slightly
 * curved in the other) as a polygon, with the box around it, the heights kept.
 */
export function boxToDataset(box: { min: Vec3; max: Vec3 }, inv: Inverse, steps = 8): { bbox: { min: Vec3; max: Vec3 }; polygon?: Vec3[] } {
  if (!inv.reprojected) return { bbox: { min: [...box.min] as Vec3, max: [...box.max] as Vec3 } };
  const { min, max } = box;
  const corners: [number, number][] = [[min[0], min[1]], [max[0], min[1]], [max[0], max[1]], [min[0], max[1]]];
  const ring: Vec3[] = [];
  for (let i = 0; i < 4; i++) {
    const [x0, y0] = corners[i], [x1, y1] = corners[(i + 1) % 4];
    for (let s = 0; s < steps; s++) ring.push(inv.fromFrame([x0 + ((x1 - x0) * s) / steps, y0 + ((y1 - y0) * s) / steps, min[2]]));
  }
  return { bbox: boundsOf(ring, min[2], max[2]), polygon: ring };
}

/** A polygon of the frame in the dataset's CRS (vertex by vertex), with its box over the heights z0…z1. */
export function polygonToDataset(polygon: Vec3[], z0: number, z1: number, inv: Inverse): { bbox: { min: Vec3; max: Vec3 }; polygon: Vec3[] } {
  const ring = polygon.map((p) => inv.fromFrame(p));
  return { bbox: boundsOf(ring, z0, z1), polygon: ring };
}

function boundsOf(ring: Vec3[], z0: number, z1: number): { min: Vec3; max: Vec3 } {
  const xs = ring.map((p) => p[0]), ys = ring.map((p) => p[1]);
  return { min: [Math.min(...xs), Math.min(...ys), z0], max: [Math.max(...xs), Math.max(...ys), z1] };
}
