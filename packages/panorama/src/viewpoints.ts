/**
 * Viewpoints for the thin clients: a grid over the drawn datasets' footprint, one viewpoint per cell that holds
 * points, at the cell's ground + eye height. The ground is a low percentile of the z of the points in the cell,
 * from the coarse nodes (a uniform subsample of each dataset): low because what stands on the ground
 * (vegetation, buildings) is above it, a percentile rather than the minimum because of low noise returns.
 */
import type { NodeRecord } from '@vantage/store';
import type { DatasetHandle, NodeData } from './cache.ts';
import { boxToFrame, toFrame, type FrameAffine } from './frame.ts';
import { PanoramaInputError, type PanoramaDataset } from './types.ts';

export interface ViewpointOptions { spacing?: number; at?: [number, number]; eyeHeight?: number }
export interface Viewpoint { position: [number, number, number]; ground: number }

/** Points read to find the ground (the coarsest levels up to this many, the roots always). */
const SAMPLE_POINTS = 300_000;
/** The ground percentile (see above). */
const GROUND_PERCENTILE = 0.05;
/** A cell with fewer sample points has no viewpoint (too little to tell the ground). */
const MIN_POINTS = 3;
/** Default grid: this many cells along the footprint's longer side, at least MIN_SPACING metres apart. */
const DEFAULT_CELLS = 8;
const MIN_SPACING = 10;
const MAX_CELLS = 10_000;

const percentile = (a: number[], q: number): number => {
  a.sort((x, y) => x - y);
  return a[Math.min(a.length - 1, Math.floor(q * a.length))];
};

export async function findViewpoints(
  datasets: PanoramaDataset[], placements: (FrameAffine | null)[], opts: ViewpointOptions,
  handleOf: (d: PanoramaDataset) => Promise<DatasetHandle>, nodeOf: (h: DatasetHandle, rec: NodeRecord) => Promise<NodeData>,
): Promise<Viewpoint[]> {
  const eye = opts.eyeHeight ?? 1.7;
  if (!Number.isFinite(eye)) throw new PanoramaInputError('eyeHeight', 'the eye height must be a number');
  const handles = await Promise.all(datasets.map(handleOf));
  const boxes = handles.map((h, i) => (placements[i] ? boxToFrame(placements[i]!, h.meta.min, h.meta.max) : h.meta));
  const min = [Math.min(...boxes.map((b) => b.min[0])), Math.min(...boxes.map((b) => b.min[1]))];
  const max = [Math.max(...boxes.map((b) => b.max[0])), Math.max(...boxes.map((b) => b.max[1]))];
  const side = Math.max(max[0] - min[0], max[1] - min[1]);
  const spacing = opts.spacing ?? Math.max(MIN_SPACING, side / DEFAULT_CELLS);
  if (!(spacing > 0) || !Number.isFinite(spacing)) throw new PanoramaInputError('spacing', 'the spacing must be a positive number of metres');
  const nx = Math.max(1, Math.ceil((max[0] - min[0]) / spacing)), ny = Math.max(1, Math.ceil((max[1] - min[1]) / spacing));
  if (!opts.at && nx * ny > MAX_CELLS) throw new PanoramaInputError('spacing', `a spacing of ${spacing} m makes ${nx * ny} viewpoints (at most ${MAX_CELLS}); use a larger one`);

  // The coarsest levels of every dataset, up to SAMPLE_POINTS points in all.
  let level = 0;
  const upTo = (l: number): number => handles.reduce((s, h) => s + [...h.nodes.values()].filter((n) => n.level <= l).reduce((a, n) => a + n.numPoints, 0), 0);
  const deepest = Math.max(...handles.map((h) => Math.max(...[...h.nodes.values()].map((n) => n.level))));
  while (level < deepest && upTo(level + 1) <= SAMPLE_POINTS) level++;
  const xs: number[] = [], ys: number[] = [], zs: number[] = [];
  for (const [k, h] of handles.entries()) {
    const recs = [...h.nodes.values()].filter((n) => n.level <= level && n.numPoints > 0);
    const a = placements[k];
    for (const d of await Promise.all(recs.map((r) => nodeOf(h, r)))) {
      const p = d.positions, [cx, cy, cz] = d.centre;
      for (let i = 0; i < d.count; i++) {
        const x = p[i * 3] + cx, y = p[i * 3 + 1] + cy, z = p[i * 3 + 2] + cz;
        const f = a ? toFrame(a, x, y, z) : [x, y, z];
        xs.push(f[0]); ys.push(f[1]); zs.push(f[2]);
      }
    }
  }

  if (opts.at) {
    const [ax, ay] = opts.at;
    if (!Number.isFinite(ax) || !Number.isFinite(ay)) throw new PanoramaInputError('at', 'at must be two numbers x,y');
    // The points near `at`: within half a spacing, widened until there are enough (or none at all).
    for (let r = spacing / 2; r <= 2 * side + spacing; r *= 2) {
      const near: number[] = [];
      for (let i = 0; i < xs.length; i++) if (Math.hypot(xs[i] - ax, ys[i] - ay) <= r) near.push(zs[i]);
      if (near.length >= MIN_POINTS) {
        const g = percentile(near, GROUND_PERCENTILE);
        return [{ position: [ax, ay, g + eye], ground: g }];
      }
    }
    return [];
  }
  const cells: number[][] = Array.from({ length: nx * ny }, () => []);
  for (let i = 0; i < xs.length; i++) {
    const cx = Math.min(nx - 1, Math.max(0, Math.floor((xs[i] - min[0]) / spacing)));
    const cy = Math.min(ny - 1, Math.max(0, Math.floor((ys[i] - min[1]) / spacing)));
    cells[cy * nx + cx].push(zs[i]);
  }
  const out: Viewpoint[] = [];
  cells.forEach((zc, k) => {
    if (zc.length < MIN_POINTS) return;
    const g = percentile(zc, GROUND_PERCENTILE);
    const x = min[0] + ((k % nx) + 0.5) * spacing, y = min[1] + (Math.floor(k / nx) + 0.5) * spacing;
    out.push({ position: [Math.min(x, max[0]), Math.min(y, max[1]), g + eye], ground: g });
  });
  return out;
}
