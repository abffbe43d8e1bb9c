/**
 * Measurements of workspaces: lengths and areas from their geometry, volumes and height profiles from the
 * points of a stored dataset (every point of the region, read from all levels of the LOD tree: every point
 * is in exactly one node). Coordinates are the dataset's (CRS units); geometry is computed relative to the
 * first vertex so large projected coordinates keep their precision.
 */
import type { DatasetMeta, Store } from '@vantage/store';

import { inPolygon, polygonArea, polylineLength, angleAt, heightDifference, type V3 } from './geometry.ts';

export { inPolygon, polygonArea, polylineLength, angleAt, heightDifference, type V3 };

export class MeasureError extends Error {
  constructor(readonly status: number, readonly code: 'bad_request' | 'not_found' | 'payload_too_large', message: string) {
    super(message);
  }
}

/**
 * Points of a dataset inside an XY box, as coordinates relative to `origin` (at most `maxPoints`). Payloads
 * are decompressed on libuv's thread pool, node by node, so the server keeps answering meanwhile.
 */
export async function readRegion(store: Store, meta: DatasetMeta, box: [number, number, number, number], origin: [number, number], maxPoints: number):
Promise<{ x: Float64Array; y: Float64Array; z: Float64Array; count: number; spacing: number }> {
  const nodes = store.queryNodes(meta.id, { min: [box[0], box[1]], max: [box[2], box[3]] });
  const total = nodes.reduce((a, n) => a + n.numPoints, 0);
  if (total > maxPoints * 4) throw new MeasureError(413, 'payload_too_large', `the region holds about ${total.toLocaleString('en-US')} points; measure at most ${maxPoints.toLocaleString('en-US')} at a time (draw a smaller region)`);
  const x: number[] = [], y: number[] = [], z: number[] = [];
  const [sx, sy, sz] = meta.scale, [ox, oy, oz] = meta.offset;
  let spacing = Infinity;
  for (const n of nodes) {
    if (!n.numPoints || !n.byteSize) continue;
    spacing = Math.min(spacing, n.spacing);
    const c = await store.readNodePointsAsync(meta.id, n);
    for (let i = 0; i < c.count; i++) {
      const px = c.X[i] * sx + ox, py = c.Y[i] * sy + oy;
      if (px < box[0] || px > box[2] || py < box[1] || py > box[3]) continue;
      x.push(px - origin[0]); y.push(py - origin[1]); z.push(c.Z[i] * sz + oz);
    }
    if (x.length > maxPoints) throw new MeasureError(413, 'payload_too_large', `the region holds more than ${maxPoints.toLocaleString('en-US')} points (draw a smaller region)`);
  }
  return { x: Float64Array.from(x), y: Float64Array.from(y), z: Float64Array.from(z), count: x.length, spacing: Number.isFinite(spacing) ? spacing : 1 };
}

function bboxOf(pts: V3[], pad = 0): [number, number, number, number] {
  let a = Infinity, b = Infinity, c = -Infinity, d = -Infinity;
  for (const p of pts) { a = Math.min(a, p[0]); b = Math.min(b, p[1]); c = Math.max(c, p[0]); d = Math.max(d, p[1]); }
  return [a - pad, b - pad, c + pad, d + pad];
}

export interface VolumeResult {
  /** Volume above the base (m³ or CRS units³), below it, and their difference. */
  above: number; below: number; net: number;
  base: number; cellSize: number; areaXY: number;
  /** Share of the polygon's grid cells that held points (empty cells count as at the base). */
  coverage: number; cells: number; points: number;
}

/**
 * Volume between the surface and a base inside a polygon: the polygon is covered by square cells whose
 * centre lies inside it; a cell's surface height is the highest point in it (the top of a stockpile,
 * roof or canopy); cells without points are reported through `coverage`.
 */
export async function volume(store: Store, meta: DatasetMeta, polygon: V3[], base: { type: 'plane'; z: number } | { type: 'lowest' }, cellSize?: number, maxPoints = 5_000_000): Promise<VolumeResult> {
  const origin: [number, number] = [polygon[0][0], polygon[0][1]];
  const poly = Float64Array.from(polygon.flatMap((p) => [p[0] - origin[0], p[1] - origin[1]]));
  const bb = bboxOf(polygon);
  const pts = await readRegion(store, meta, bb, origin, maxPoints);
  const cs = cellSize ?? Math.max(pts.spacing * 2, 1e-3);
  const x0 = bb[0] - origin[0], y0 = bb[1] - origin[1];
  const nx = Math.max(1, Math.ceil((bb[2] - bb[0]) / cs)), ny = Math.max(1, Math.ceil((bb[3] - bb[1]) / cs));
  if (nx * ny > 25_000_000) throw new MeasureError(400, 'bad_request', `cell size ${cs} makes ${nx * ny} cells; use a larger cellSize`);
  const top = new Float64Array(nx * ny).fill(-Infinity);
  let lowest = Infinity, used = 0;
  for (let i = 0; i < pts.count; i++) {
    const cx = Math.min(nx - 1, Math.floor((pts.x[i] - x0) / cs)), cy = Math.min(ny - 1, Math.floor((pts.y[i] - y0) / cs));
    if (!inPolygon(pts.x[i], pts.y[i], poly)) continue;
    used++;
    const k = cy * nx + cx;
    if (pts.z[i] > top[k]) top[k] = pts.z[i];
    if (pts.z[i] < lowest) lowest = pts.z[i];
  }
  if (!used) throw new MeasureError(400, 'bad_request', 'no points of the dataset lie inside the polygon');
  const b = base.type === 'plane' ? base.z : lowest;
  let above = 0, below = 0, cells = 0, covered = 0;
  const area = cs * cs;
  for (let cy = 0; cy < ny; cy++) {
    for (let cx = 0; cx < nx; cx++) {
      if (!inPolygon(x0 + (cx + 0.5) * cs, y0 + (cy + 0.5) * cs, poly)) continue;
      cells++;
      const t = top[cy * nx + cx];
      if (t === -Infinity) continue;
      covered++;
      if (t > b) above += (t - b) * area; else below += (b - t) * area;
    }
  }
  return { above, below, net: above - below, base: b, cellSize: cs, areaXY: cells * area, coverage: cells ? covered / cells : 0, cells, points: used };
}

export interface ProfileResult {
  length: number; width: number;
  /** Per point: distance along the line, signed offset from it, height; sorted by distance. */
  station: number[]; offset: number[]; z: number[];
  points: number; truncated: boolean; minZ: number; maxZ: number;
}

/** Height profile: the points within width / 2 of the line, by distance along it (at most `maxOut`, evenly thinned). */
export async function profile(store: Store, meta: DatasetMeta, line: V3[], width: number, maxPoints = 5_000_000, maxOut = 100_000): Promise<ProfileResult> {
  const origin: [number, number] = [line[0][0], line[0][1]];
  const half = width / 2;
  const pts = await readRegion(store, meta, bboxOf(line, half), origin, maxPoints);
  const v = line.map((p) => [p[0] - origin[0], p[1] - origin[1]]);
  const cum = [0];
  for (let i = 1; i < v.length; i++) cum.push(cum[i - 1] + Math.hypot(v[i][0] - v[i - 1][0], v[i][1] - v[i - 1][1]));
  const out: [number, number, number][] = [];
  for (let i = 0; i < pts.count; i++) {
    let best = Infinity, st = 0, off = 0;
    for (let s = 1; s < v.length; s++) {
      const ax = v[s - 1][0], ay = v[s - 1][1], dx = v[s][0] - ax, dy = v[s][1] - ay;
      const len2 = dx * dx + dy * dy;
      const t = len2 > 0 ? Math.max(0, Math.min(1, ((pts.x[i] - ax) * dx + (pts.y[i] - ay) * dy) / len2)) : 0;
      const qx = ax + t * dx - pts.x[i], qy = ay + t * dy - pts.y[i];
      const d = Math.hypot(qx, qy);
      if (d < best) {
        best = d;
        st = cum[s - 1] + t * Math.sqrt(len2);
        off = len2 > 0 ? (dx * (pts.y[i] - ay) - dy * (pts.x[i] - ax)) / Math.sqrt(len2) : d;
      }
    }
    if (best <= half) out.push([st, off, pts.z[i]]);
  }
  out.sort((a, b) => a[0] - b[0]);
  const step = Math.max(1, Math.ceil(out.length / maxOut));
  const kept = step === 1 ? out : out.filter((_, i) => i % step === 0);
  let minZ = Infinity, maxZ = -Infinity;
  for (const p of out) { minZ = Math.min(minZ, p[2]); maxZ = Math.max(maxZ, p[2]); }
  return {
    length: cum[cum.length - 1], width, station: kept.map((p) => p[0]), offset: kept.map((p) => p[1]), z: kept.map((p) => p[2]),
    points: out.length, truncated: step > 1, minZ: out.length ? minZ : NaN, maxZ: out.length ? maxZ : NaN,
  };
}

type MeasurementInput =
  | { type: 'point'; position: V3 }
  | { type: 'height'; points: [V3, V3] }
  | { type: 'angle'; points: [V3, V3, V3] }
  | { type: 'distance'; points: V3[] }
  | { type: 'area'; polygon: V3[] }
  | { type: 'volume'; dataset: string; polygon: V3[]; base: { type: 'plane'; z: number } | { type: 'lowest' }; cellSize?: number }
  | { type: 'profile'; dataset: string; line: V3[]; width: number };

/** A measurement's result: geometry alone for distance and area, the dataset's points for volume and profile. */
export async function measure(store: Store, data: unknown, ctx: { canView: (datasetId: string) => boolean | Promise<boolean>; workspaceDatasets: string[] }): Promise<unknown> {
  const m = data as MeasurementInput;
  if (m.type === 'point') return { position: m.position };
  if (m.type === 'height') return heightDifference(m.points[0], m.points[1]);
  if (m.type === 'angle') return angleAt(m.points[0], m.points[1], m.points[2]);
  if (m.type === 'distance') return polylineLength(m.points);
  if (m.type === 'area') return polygonArea(m.polygon);
  const meta = (await ctx.canView(m.dataset)) ? store.getDataset(m.dataset) : undefined;
  if (!meta) throw new MeasureError(404, 'not_found', `no dataset ${m.dataset}`);
  if (!ctx.workspaceDatasets.includes(m.dataset)) throw new MeasureError(400, 'bad_request', `dataset ${m.dataset} is not in this workspace`);
  if (m.type === 'volume') return { ...(await volume(store, meta, m.polygon, m.base, m.cellSize)), ...polygonArea(m.polygon), datasetVersion: meta.dir };
  return { ...(await profile(store, meta, m.line, m.width)), datasetVersion: meta.dir };
}
