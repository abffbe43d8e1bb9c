/**
 * The panorama figures of the engine itself: PanoramaRenderer (@vantage/panorama) called directly on the bench
 * store, with the API's defaults (@vantage/panorama/names: round splats of size 1, EDL 1 / 1.4, the viewer's background, the
 * engine's default budget unless BENCH_PANORAMA_BUDGET), and the colour image encoded to JPEG through sharp as
 * the API does (quality 85, the API's default).
 *
 * cold: a fresh renderer (no decoded node in its cache; the OS file cache is warm, the store was just read).
 * warm: the same renderer, a new heading at the same position, then new positions nearby: its nodes are
 * mostly cached, which is what a viewer turning and walking does.
 */
import sharp from 'sharp';
import { DEFAULT_BUDGET, PanoramaRenderer, selectNodes, type PanoramaDataset, type RenderRequest, type Rendered } from '@vantage/panorama';
import { pixelAngle } from '@vantage/panorama/projection';
import { PANORAMA_DEFAULTS, PANORAMA_LIMITS } from '@vantage/panorama/names';
import type { Store } from '@vantage/store';

export type Stage = 'select' | 'load' | 'colour' | 'raster' | 'edl' | 'encode' | 'total';
export const STAGES: Stage[] = ['select', 'load', 'colour', 'raster', 'edl', 'encode', 'total'];

export interface Row {
  what: string; projection: 'ods' | 'equirect'; width: number; height: number;
  position: [number, number, number]; heading: number;
  points: number; nodes: number; loadedNodes: number; bytes: number;
  seconds: Record<Stage, number>;
}

const hex = (s: string): [number, number, number] => [0, 2, 4].map((i) => parseInt(s.slice(i, i + 2), 16)) as [number, number, number];

export function benchRequest(ds: PanoramaDataset, view: { projection: 'ods' | 'equirect'; width: number; height: number; position: [number, number, number]; heading: number }, budget?: number): RenderRequest {
  return {
    ...view, ipd: PANORAMA_DEFAULTS.ipd, datasets: [ds],
    style: { style: 'rgb', ramp: PANORAMA_DEFAULTS.ramp, hidden: [] },
    shape: PANORAMA_DEFAULTS.shape, size: PANORAMA_DEFAULTS.size, edl: { ...PANORAMA_DEFAULTS.edl },
    // The engine's own default budget unless given (what the API uses when the query names none).
    budget: budget ?? DEFAULT_BUDGET, background: hex(PANORAMA_DEFAULTS.bg),
  };
}

export async function encodeJpeg(r: Rendered): Promise<Buffer> {
  return sharp(Buffer.from(r.color.buffer, r.color.byteOffset, r.color.byteLength), { raw: { width: r.view.width, height: r.view.height, channels: 3 } })
    .jpeg({ quality: PANORAMA_DEFAULTS.quality }).toBuffer();
}

export async function measure(renderer: PanoramaRenderer, what: string, req: RenderRequest): Promise<Row> {
  const t0 = performance.now();
  const r = await renderer.render(req);
  const t1 = performance.now();
  const jpeg = await encodeJpeg(r);
  const encode = (performance.now() - t1) / 1000;
  const s = r.stats.seconds;
  return {
    what, projection: req.projection as 'ods' | 'equirect', width: req.width, height: req.height, position: req.position, heading: req.heading,
    points: r.stats.points, nodes: r.stats.nodes, loadedNodes: r.stats.loadedNodes, bytes: jpeg.length,
    // total: the render call as the caller waits for it, plus the encode (what an API request adds before its bytes).
    seconds: { select: s.select, load: s.load, colour: s.colour, raster: s.raster, edl: s.edl, encode, total: (t1 - t0) / 1000 + encode },
  };
}

/**
 * One projection's series: cold (a fresh renderer), then warm turns (new headings) and warm steps (positions
 * nearby, new headings), each a separate render.
 */
export async function series(store: Store, ds: PanoramaDataset, opts: {
  projection: 'ods' | 'equirect'; width: number; height: number; positions: [number, number, number][]; budget?: number; workers?: number;
}): Promise<Row[]> {
  const rows: Row[] = [];
  const view = (position: [number, number, number], heading: number) => benchRequest(ds, { projection: opts.projection, width: opts.width, height: opts.height, position, heading }, opts.budget);
  const [a, ...near] = opts.positions;
  const renderer = new PanoramaRenderer(store, { workers: opts.workers });
  try {
    rows.push(await measure(renderer, 'cold', view(a, 0)));
    for (const h of [90, 200, 300]) rows.push(await measure(renderer, 'warm: new heading', view(a, h)));
    for (const [i, p] of near.entries()) rows.push(await measure(renderer, 'warm: new position', view(p, 45 + 60 * i)));
  } finally {
    await renderer.close();
  }
  // A second cold start, so the cold figure is not one sample.
  const again = new PanoramaRenderer(store, { workers: opts.workers });
  try {
    rows.push(await measure(again, 'cold', view(near[0] ?? a, 120)));
  } finally {
    await again.close();
  }
  return rows;
}

/**
 * What the LOD selection asks for at a viewpoint with no budget to speak of (the API's most, 30 M) against
 * the default budget: the figure behind the engine's DEFAULT_BUDGET (how much of the want it cuts).
 */
export function selectionWant(store: Store, datasetId: string, view: { projection: 'ods' | 'equirect'; width: number; height: number; position: [number, number, number] }): { wanted: number; nodes: number; truncated: boolean; budget: number; atDefault: number; truncatedAtDefault: boolean } {
  const nodes = new Map(store.nodes(datasetId).map((n) => [n.key, n]));
  const pa = pixelAngle({ ...view, heading: 0, ipd: PANORAMA_DEFAULTS.ipd });
  const all = selectNodes([{ nodes }], { position: view.position, pixelAngle: pa, budget: PANORAMA_LIMITS.maxBudget });
  const def = selectNodes([{ nodes }], { position: view.position, pixelAngle: pa, budget: DEFAULT_BUDGET });
  return { wanted: all.points, nodes: all.nodes.length, truncated: all.truncated, budget: DEFAULT_BUDGET, atDefault: def.points, truncatedAtDefault: def.truncated };
}
