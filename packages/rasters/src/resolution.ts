/**
 * The default cell size of a dataset's rasters, from its point density: twice the mean point spacing,
 * rounded to 1, 2 or 5 × 10^k units. A cell of twice the spacing holds about four points: the DSM and the
 * orthophoto rarely miss a cell, and the ground points (a third to a half of the returns in built-up or
 * wooded scenes) still land in most cells of the DTM, the rest being interpolated.
 *
 * The density is points per unit² of the area the data covers, not of its bounding box (a diagonal strip
 * covers a fraction of its box): the tight x/y boxes of the leaf nodes (of the nodes read) are marked on a
 * 256 × 256 grid over the extent, and the marked cells are the area.
 */
import type { NodeRecord } from '@vantage/store';
import { MAX_CELLS } from './grid.ts';

const FOOTPRINT = 256;

/** Points per unit² over the footprint of the leaf nodes. */
export function pointDensity(nodes: readonly Pick<NodeRecord, 'key' | 'min' | 'max' | 'childMask' | 'numPoints'>[], pointCount: number, bbox?: readonly number[]): number {
  // The leaves of what was read: a read down to a maxLevel stops above the tree's leaves.
  const keys = new Set(nodes.map((n) => n.key));
  const isLeaf = (n: Pick<NodeRecord, 'key' | 'childMask'>): boolean => {
    for (let o = 0; o < 8; o++) if (n.childMask & (1 << o) && keys.has(n.key + o)) return false;
    return true;
  };
  const leaves = nodes.filter((n) => n.numPoints > 0 && isLeaf(n));
  if (!leaves.length || pointCount <= 0) return NaN;
  let minx = Infinity, miny = Infinity, maxx = -Infinity, maxy = -Infinity;
  const boxes = leaves.map((n) => {
    const b = bbox ? [Math.max(n.min[0], bbox[0]), Math.max(n.min[1], bbox[1]), Math.min(n.max[0], bbox[2]), Math.min(n.max[1], bbox[3])] : [n.min[0], n.min[1], n.max[0], n.max[1]];
    if (b[2] >= b[0] && b[3] >= b[1]) { minx = Math.min(minx, b[0]); miny = Math.min(miny, b[1]); maxx = Math.max(maxx, b[2]); maxy = Math.max(maxy, b[3]); }
    return b;
  });
  const c = Math.max(maxx - minx, maxy - miny) / FOOTPRINT;
  if (!(c > 0)) return NaN;
  const mark = new Uint8Array(FOOTPRINT * FOOTPRINT);
  for (const b of boxes) {
    if (!(b[2] >= b[0] && b[3] >= b[1])) continue;
    const i0 = Math.min(FOOTPRINT - 1, Math.floor((b[0] - minx) / c)), i1 = Math.min(FOOTPRINT - 1, Math.floor((b[2] - minx) / c));
    const j0 = Math.min(FOOTPRINT - 1, Math.floor((b[1] - miny) / c)), j1 = Math.min(FOOTPRINT - 1, Math.floor((b[3] - miny) / c));
    for (let j = j0; j <= j1; j++) mark.fill(1, j * FOOTPRINT + i0, j * FOOTPRINT + i1 + 1);
  }
  let cells = 0;
  for (const m of mark) cells += m;
  return pointCount / (cells * c * c);
}

/** 1, 2 or 5 × 10^k nearest to v (in ratio). */
export function niceStep(v: number): number {
  const e = Math.floor(Math.log10(v));
  let best = NaN, err = Infinity;
  for (const k of [e - 1, e, e + 1]) {
    for (const m of [1, 2, 5]) {
      const s = m * 10 ** k, d = Math.abs(Math.log(v / s));
      if (d < err) { err = d; best = s; }
    }
  }
  return Number(best.toPrecision(6));
}

/** The next nice step above s (1 → 2 → 5 → 10 …). */
const nextStep = (s: number): number => niceStep(s * (Math.round(s / 10 ** Math.floor(Math.log10(s))) === 2 ? 2.5 : 2));

/**
 * The default resolution for a dataset of these bounds and density: 2 × spacing, rounded, and coarser
 * until the grid fits MAX_CELLS.
 */
export function autoResolution(density: number, min: readonly number[], max: readonly number[]): number {
  if (!(density > 0) || !Number.isFinite(density)) throw new RangeError('cannot derive a resolution: the dataset has no point density (no points?)');
  let cell = niceStep(2 / Math.sqrt(density));
  const cells = (s: number): number => (Math.floor(max[0] / s) - Math.floor(min[0] / s) + 1) * (Math.floor(max[1] / s) - Math.floor(min[1] / s) + 1);
  while (cells(cell) > MAX_CELLS) cell = nextStep(cell);
  return cell;
}
