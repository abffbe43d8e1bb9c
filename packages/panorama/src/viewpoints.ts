/**
 * Viewpoints for the thin clients: a grid over the drawn datasets' footprint, one viewpoint per cell that holds
 * points, at the ground + eye height where the viewpoint is. The ground comes from the coarse nodes (a uniform
 * subsample of each dataset) binned into small squares of about 4 sample points: each square's lowest z
 * (what stands on the ground, vegetation and buildings, is above it), and the ground at a place is the median
 * of the squares' lows around it (3 × 3, widened while empty): a low noise return moves one square, not the
 * median. Before, the ground was the 5th percentile of a whole grid cell (1/8 of the footprint): on a slope
 * that is the foot of the slope, and the viewpoint over the demo store's centre stood 2.3 m under the ground
 * there (every point within 20 m was above the eye).
 */
import type { NodeRecord } from '@vantage/store';
import type { DatasetHandle, NodeData } from './cache.ts';
import { boxToFrame, toFrame, type FrameAffine } from './frame.ts';
import { PanoramaInputError, type PanoramaDataset } from './types.ts';

export interface ViewpointOptions { spacing?: number; at?: [number, number]; eyeHeight?: number }
export interface Viewpoint { position: [number, number, number]; ground: number }

/** Points read to find the ground (the coarsest levels up to this many, the roots always). */
const SAMPLE_POINTS = 300_000;
/** A cell with fewer sample points has no viewpoint (too little to tell the ground). */
const MIN_POINTS = 3;
/** Sample points per ground square, on average (see above). */
const PER_SQUARE = 4;
/** Default grid: this many cells along the footprint's longer side, at least MIN_SPACING metres apart. */
const DEFAULT_CELLS = 8;
const MIN_SPACING = 10;
const MAX_CELLS = 10_000;

const median = (a: number[]): number => {
  a.sort((x, y) => x - y);
  return a[a.length >> 1];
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

  const groundAt = groundModel(xs, ys, zs, min, max);
  if (opts.at) {
    const [ax, ay] = opts.at;
    if (!Number.isFinite(ax) || !Number.isFinite(ay)) throw new PanoramaInputError('at', 'at must be two numbers x,y');
    const g = groundAt(ax, ay, 2 * side + spacing);
    return g === null ? [] : [{ position: [ax, ay, g + eye], ground: g }];
  }
  const cells = new Uint32Array(nx * ny);
  for (let i = 0; i < xs.length; i++) {
    const cx = Math.min(nx - 1, Math.max(0, Math.floor((xs[i] - min[0]) / spacing)));
    const cy = Math.min(ny - 1, Math.max(0, Math.floor((ys[i] - min[1]) / spacing)));
    cells[cy * nx + cx]++;
  }
  const out: Viewpoint[] = [];
  cells.forEach((count, k) => {
    if (count < MIN_POINTS) return;
    const x = Math.min(min[0] + ((k % nx) + 0.5) * spacing, max[0]), y = Math.min(min[1] + (Math.floor(k / nx) + 0.5) * spacing, max[1]);
    const g = groundAt(x, y, spacing);
    if (g !== null) out.push({ position: [x, y, g + eye], ground: g });
  });
  return out;
}

/**
 * The ground at x, y (see the header): the median of the lowest z of each sample square within the 3 × 3
 * squares around it, widened ring by ring while there are none, up to `reach` metres; null past that.
 */
function groundModel(xs: number[], ys: number[], zs: number[], min: number[], max: number[]): (x: number, y: number, reach: number) => number | null {
  const n = xs.length;
  const w = Math.max(max[0] - min[0], 1e-9), h = Math.max(max[1] - min[1], 1e-9);
  const size = Math.max(Math.sqrt((w * h * PER_SQUARE) / Math.max(n, 1)), 1e-6);
  const bx = Math.min(4096, Math.max(1, Math.ceil(w / size))), by = Math.min(4096, Math.max(1, Math.ceil(h / size)));
  const cw = w / bx, ch = h / by;
  const low = new Float64Array(bx * by).fill(Infinity);
  for (let i = 0; i < n; i++) {
    const u = Math.min(bx - 1, Math.max(0, Math.floor((xs[i] - min[0]) / cw))), v = Math.min(by - 1, Math.max(0, Math.floor((ys[i] - min[1]) / ch)));
    if (zs[i] < low[v * bx + u]) low[v * bx + u] = zs[i];
  }
  return (x, y, reach) => {
    const u = Math.floor((x - min[0]) / cw), v = Math.floor((y - min[1]) / ch);
    const lows: number[] = [];
    for (let r = 1; r <= Math.max(bx, by) + Math.abs(u) + Math.abs(v); r++) {
      lows.length = 0;
      for (let j = Math.max(0, v - r); j <= Math.min(by - 1, v + r); j++) {
        for (let i = Math.max(0, u - r); i <= Math.min(bx - 1, u + r); i++) {
          const z = low[j * bx + i];
          if (z === Infinity) continue;
          const dx = Math.max(0, Math.abs(min[0] + (i + 0.5) * cw - x) - cw / 2), dy = Math.max(0, Math.abs(min[1] + (j + 0.5) * ch - y) - ch / 2);
          if (Math.hypot(dx, dy) <= reach) lows.push(z);
        }
      }
      if (lows.length) return median(lows);
      if ((r - 1) * Math.min(cw, ch) > reach) return null;
    }
    return null;
  };
}
