/** Lon/lat query boxes to a dataset's own coordinates. */
import proj4 from 'proj4';
import { projDefinition, type DatasetMeta, type Rect } from '@vantage/store';

interface Converter { forward(p: number[]): number[] }
const converters = new Map<string, Converter | null>();

function converterFor(meta: DatasetMeta): Converter | null {
  const def = projDefinition(meta.crs);
  if (!def) return null;
  let c = converters.get(def);
  if (c === undefined) {
    try {
      c = proj4('EPSG:4326', def) as unknown as Converter;
    } catch {
      c = null;
    }
    if (converters.size > 256) converters.clear();
    converters.set(def, c);
  }
  return c;
}

/**
 * The part of a lon/lat box over a dataset, as an x/y box in the dataset's CRS. The box is first clipped to
 * the dataset's footprint (so a world-sized box never goes through a projection far outside its zone), then
 * its edges are sampled (a lon/lat rectangle is curved in a projected CRS) and the result padded slightly.
 * Returns the dataset's whole x/y extent when the box covers the footprint or the transform fails (a
 * superset is always correct for a node query), and undefined when the box misses the footprint.
 */
export function lonLatBoxToDataset(meta: DatasetMeta, box: Rect): { min: number[]; max: number[] } | undefined {
  const fp = meta.footprint;
  const whole = { min: [meta.min[0], meta.min[1]], max: [meta.max[0], meta.max[1]] };
  const r: Rect = [Math.max(box[0], fp[0]), Math.max(box[1], fp[1]), Math.min(box[2], fp[2]), Math.min(box[3], fp[3])];
  if (r[0] > r[2] || r[1] > r[3]) return undefined;
  if (r[0] === fp[0] && r[1] === fp[1] && r[2] === fp[2] && r[3] === fp[3]) return whole;
  const conv = converterFor(meta);
  if (!conv) return whole;
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  const N = 16;
  try {
    for (let i = 0; i <= N; i++) {
      for (let j = 0; j <= N; j++) {
        if (i !== 0 && i !== N && j !== 0 && j !== N) continue;
        const [x, y] = conv.forward([r[0] + ((r[2] - r[0]) * i) / N, r[1] + ((r[3] - r[1]) * j) / N]);
        if (!Number.isFinite(x) || !Number.isFinite(y)) return whole;
        x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y);
      }
    }
  } catch {
    return whole;
  }
  // Edge sampling can miss a little of the curved outline; pad by 1 % of the box.
  const px = Math.max(1e-6, (x1 - x0) * 0.01), py = Math.max(1e-6, (y1 - y0) * 0.01);
  return { min: [x0 - px, y0 - py], max: [x1 + px, y1 + py] };
}
