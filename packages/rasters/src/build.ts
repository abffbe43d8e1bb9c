/**
 * Building a dataset's rasters: which points are ground (`resolveGround`), which products (`resolveProducts`),
 * the grid (`planRasters`), and the products written as GeoTIFFs and published (`writeRasters`). Both the
 * pipeline node writers.rasters (points from its input stream) and `buildRasters` (points read straight from
 * the store: the benchmarks, scripts) run through these.
 */
import fs from 'node:fs';
import path from 'node:path';
import { Store, type DatasetMeta, type NodeRecord } from '@vantage/store';
import { rasterCrs, wgs84Bounds } from './crs.ts';
import { encodeGeoTiff } from './geotiff.ts';
import { NoGroundError, PRODUCTS, RasterAccumulator, gridFor, type ProductName, type RasterGrid } from './grid.ts';
import { autoResolution, pointDensity } from './resolution.ts';
import { beginRasters, publishRasters, publishRastersAsync, workFile, type GroundSource, type RasterEntry, type RasterIndex } from './stored.ts';

/** Where the DTM's ground points come from: 'auto' (the "classes" layer when the dataset has one, else class 2). */
export type GroundOption = 'auto' | 'class2' | `layer:${string}`;
/** The layer the classifier (pipelines/classify.json) writes, which 'auto' prefers. */
export const CLASSES_LAYER = 'classes';

export interface ResolvedGround extends GroundSource {
  /** The layer whose `classification` column gives the classes, when not the file's. */
  layer?: string;
}

/** The ground source an option names, checked against the dataset (a named layer must exist and hold classes). */
export function resolveGround(store: Store, meta: DatasetMeta, option: GroundOption = 'auto'): ResolvedGround {
  const layerWithClasses = (name: string): { version: string } | null => {
    const l = store.getLayer(meta.id, name);
    return l && l.attributes.some((a) => a.name === 'classification') ? l : null;
  };
  if (option === 'class2') return { ground: 'class2' };
  if (option === 'auto') {
    const l = layerWithClasses(CLASSES_LAYER);
    return l ? { ground: `layer:${CLASSES_LAYER}`, layer: CLASSES_LAYER, layerVersion: l.version, auto: true } : { ground: 'class2', auto: true };
  }
  const m = /^layer:([a-z][a-z0-9_-]{0,63})$/.exec(option);
  if (!m) throw new Error(`ground: "${option}" is not 'auto', 'class2' or 'layer:<name>'`);
  const l = store.getLayer(meta.id, m[1]);
  if (!l) throw new Error(`ground: dataset "${meta.id}" has no layer "${m[1]}" (layers: ${store.listLayers(meta.id).map((x) => x.name).join(', ') || 'none'})`);
  if (!layerWithClasses(m[1])) throw new Error(`ground: layer "${m[1]}" of dataset "${meta.id}" has no classification column (it holds ${l.attributes.map((a) => a.name).join(', ')})`);
  return { ground: option, layer: m[1], layerVersion: l.version };
}

/** Whether stored rasters were made from another ground source than the one 'auto' / their option gives now. */
export function groundIsStale(store: Store, meta: DatasetMeta, g: GroundSource): boolean {
  try {
    const now = resolveGround(store, meta, g.auto ? 'auto' : (g.ground as GroundOption));
    return now.ground !== g.ground || now.layerVersion !== g.layerVersion;
  } catch {
    return true; // the layer they came from is gone
  }
}

const hasRgb = (meta: Pick<DatasetMeta, 'dimensions'>): boolean => ['red', 'green', 'blue'].every((c) => meta.dimensions.some((d) => d.name === c));

/** The products to build: 'auto' is DTM, DSM and, when the points have colours, the orthophoto. */
export function resolveProducts(meta: Pick<DatasetMeta, 'id' | 'dimensions' | 'pointFormat'>, products: readonly ProductName[] | 'auto' = 'auto'): ProductName[] {
  if (products === 'auto') return PRODUCTS.filter((p) => p !== 'ortho' || hasRgb(meta));
  if (!products.length) throw new Error('products: name at least one of dtm, dsm, ortho (or "auto")');
  if (products.includes('ortho') && !hasRgb(meta)) {
    throw new Error(`products: dataset "${meta.id}" has no RGB colours (point format ${meta.pointFormat}): an orthophoto needs them; leave "ortho" out (or use "auto")`);
  }
  return PRODUCTS.filter((p) => products.includes(p));
}

/** The grid for these points: `resolution` in the dataset's units, or the default from the point density. */
export function planRasters(nodes: readonly NodeRecord[], pointCount: number, min: readonly number[], max: readonly number[], resolution?: number, bbox?: readonly number[]): RasterGrid {
  const cell = resolution ?? autoResolution(pointDensity(nodes, pointCount, bbox), min, max);
  return gridFor(min, max, cell);
}

export interface WriteRastersOptions {
  store: Store;
  meta: DatasetMeta;
  products: ProductName[];
  ground: ResolvedGround;
  /** Time spent reading and rasterising the points (shared by the products), ms. */
  readMs: number;
  log?: (line: string) => void;
}

/** Products encoded in a work folder, not yet visible (`publishRasters` makes them so; removing the folder drops them). */
export interface PreparedRasters { workDir: string; entries: RasterEntry[] }

/**
 * The products of an accumulator encoded as GeoTIFFs in a work folder under the store's tmp/. Every product
 * is built before any is published, so an error (no ground points) leaves the stored rasters as they were.
 */
export function prepareRasters(acc: RasterAccumulator, o: WriteRastersOptions): PreparedRasters {
  const { store, meta } = o;
  const crs = rasterCrs(meta);
  const g = acc.grid;
  const bounds: [number, number, number, number] = [g.x0, g.y1 - g.ny * g.cell, g.x0 + g.nx * g.cell, g.y1];
  const wgs84 = wgs84Bounds(crs, bounds);
  const geo = { x0: g.x0, y1: g.y1, cell: g.cell, epsg: crs.epsg, wkt: crs.wkt, geographic: crs.geographic };
  const work = beginRasters(store);
  try {
    const entries: RasterEntry[] = [];
    for (const name of o.products) {
      const t0 = performance.now();
      let tif: Buffer;
      let heightRange: [number, number] | undefined;
      if (name === 'ortho') tif = encodeGeoTiff({ kind: 'rgba8', width: g.nx, height: g.ny, data: acc.ortho() }, geo);
      else {
        let z: Float32Array;
        try { z = name === 'dtm' ? acc.dtm() : acc.dsm(); } catch (e) {
          if (e instanceof NoGroundError) {
            throw new Error(`dataset "${meta.id}" has no ground points (${o.ground.layer ? `class 2 in the classification of layer "${o.ground.layer}"` : 'class 2 in its points'}): a DTM needs them; classify it first (pipelines/classify.json, layer "classes") or leave "dtm" out of the products`);
          }
          throw e;
        }
        heightRange = range(z);
        tif = encodeGeoTiff({ kind: 'float32', width: g.nx, height: g.ny, data: z }, geo);
      }
      const entry: RasterEntry = {
        name, version: work.version, width: g.nx, height: g.ny, resolution: g.cell, x0: g.x0, y1: g.y1, bounds, wgs84,
        ...(heightRange ? { heightRange } : {}),
        ground: { ground: o.ground.ground, ...(o.ground.layerVersion ? { layerVersion: o.ground.layerVersion } : {}), ...(o.ground.auto ? { auto: true } : {}) },
        file: `${name}.tif`, bytes: tif.length, buildMs: 0, readMs: Math.round(o.readMs), points: acc.stats.points, createdAt: new Date().toISOString(),
      };
      fs.writeFileSync(workFile(work.workDir, entry), tif);
      entry.buildMs = Math.round(performance.now() - t0);
      o.log?.(`${name}: ${g.nx} × ${g.ny} cells of ${g.cell} units, ${(tif.length / 2 ** 20).toFixed(1)} MiB, built in ${(entry.buildMs / 1000).toFixed(2)} s (+ ${(o.readMs / 1000).toFixed(2)} s reading, shared)`);
      entries.push(entry);
    }
    return { workDir: work.workDir, entries };
  } catch (e) {
    fs.rmSync(work.workDir, { recursive: true, force: true });
    throw e;
  }
}

/** prepareRasters, then published at once (embedded store; writeRastersAsync on any). */
export function writeRasters(acc: RasterAccumulator, o: WriteRastersOptions): { index: RasterIndex; entries: RasterEntry[] } {
  const p = prepareRasters(acc, o);
  return { index: publishRasters(o.store, o.meta, p.workDir, p.entries), entries: p.entries };
}

/** writeRasters on any store (with a storage backend: uploaded, then the shared index replaced). */
export async function writeRastersAsync(acc: RasterAccumulator, o: WriteRastersOptions): Promise<{ index: RasterIndex; entries: RasterEntry[] }> {
  const p = prepareRasters(acc, o);
  return { index: await publishRastersAsync(o.store, o.meta, p.workDir, p.entries), entries: p.entries };
}

function range(z: Float32Array): [number, number] {
  let lo = Infinity, hi = -Infinity;
  for (let k = 0; k < z.length; k++) { const v = z[k]; if (v < lo) lo = v; if (v > hi) hi = v; }
  return lo <= hi ? [lo, hi] : [0, 0];
}

export interface BuildRastersOptions {
  /** The store (an open one, or its folder). */
  store: Store | string;
  dataset: string;
  /** Default 'auto': DTM, DSM, and the orthophoto when the points have RGB. */
  products?: ProductName[] | 'auto';
  /** Cell size in the dataset's units; default from the point density (resolution.ts). */
  resolution?: number;
  /** Default 'auto'. */
  ground?: GroundOption;
  /** Progress lines (one per product with its build time). */
  log?: (line: string) => void;
}

export interface BuildRastersResult {
  dataset: string;
  /** The products built (their entries in the rasters index: version, size, resolution, buildMs, readMs…). */
  entries: RasterEntry[];
  /** Reading and rasterising the points (shared by the products), ms. */
  readMs: number;
  /** Area of the grid, km² (dataset units taken as metres, × the CRS's unit when it is not). */
  areaKm2: number;
  points: number;
}

type Num = ArrayLike<number>;

/** Reads a stored dataset (every node) and builds, writes and publishes its rasters. */
export async function buildRasters(o: BuildRastersOptions): Promise<BuildRastersResult> {
  const store = typeof o.store === 'string' ? Store.open(path.resolve(o.store), { create: false }) : o.store;
  try {
    const meta = store.getDataset(o.dataset);
    if (!meta) throw new Error(`no dataset "${o.dataset}" in store ${store.root}`);
    const products = resolveProducts(meta, o.products ?? 'auto');
    const ground = resolveGround(store, meta, o.ground ?? 'auto');
    // A storage backend (cluster mode): the version's files (and its layers') downloaded to this host first.
    await store.materialize(meta.id);
    const nodes = store.nodes(meta.id);
    const grid = planRasters(nodes, meta.pointCount, meta.min, meta.max, o.resolution);
    const t0 = performance.now();
    const acc = new RasterAccumulator(grid, new Set(products));
    const reader = store.openNodeReader(meta);
    try {
      for (const n of nodes) {
        const c = reader.points(n);
        const classes = (ground.layer ? store.layerNode(meta.id, ground.layer, n.key)!.attributes.classification : c.attributes.classification) as Num | undefined;
        if (!classes) throw new Error(`dataset "${meta.id}" has no classification attribute: ground points cannot be told`);
        const a = c.attributes as Record<string, Num | undefined>;
        acc.add({ count: c.count, X: c.X, Y: c.Y, Z: c.Z, scale: meta.scale, offset: meta.offset, classes, red: a.red, green: a.green, blue: a.blue });
        await new Promise<void>((r) => setImmediate(r));
      }
    } finally {
      reader.close();
    }
    const readMs = performance.now() - t0;
    const { entries } = store.storage ? await writeRastersAsync(acc, { store, meta, products, ground, readMs, log: o.log }) : writeRasters(acc, { store, meta, products, ground, readMs, log: o.log });
    const unit = rasterCrs(meta).heightUnit;
    return { dataset: meta.id, entries, readMs, areaKm2: (grid.nx * grid.cell * unit) * (grid.ny * grid.cell * unit) / 1e6, points: acc.stats.points };
  } finally {
    if (typeof o.store === 'string') store.close();
  }
}
