/**
 * Rasters beside their dataset version, published atomically:
 *
 *   datasets/<id>@<build>/rasters/index.json                 the current products (RasterIndex), replaced by rename
 *   datasets/<id>@<build>/rasters/<name>@<version>/<name>.tif one folder per build of a product
 *
 * A build writes its GeoTIFFs in a work folder under the store's `tmp/`, moves each product folder into
 * `rasters/`, then replaces `index.json` in one rename; only then are the folders it replaced removed. A
 * reader sees the old products or the new ones, never half a set; a build that dies leaves folders no index
 * names, removed by the next build (their version starts with the dead writer's pid). Living in the dataset
 * version's folder, rasters go with a re-ingest; the index records the ground source (and the layer version
 * it was read from), so rasters made before the classifier's layer changed are known to be stale.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { processAlive, type DatasetMeta, type Store } from '@vantage/store';

export const RASTERS_DIR = 'rasters';
const INDEX = 'index.json';

export const GroundSourceSchema = z.object({
  /** Where ground points came from: the file's class 2, or a layer's classification column. */
  ground: z.string().regex(/^(class2|layer:[a-z][a-z0-9_-]{0,63})$/),
  /** The layer's version the classes were read from. */
  layerVersion: z.string().optional(),
  /** Chosen by 'auto' (so a classes layer computed later makes it stale). */
  auto: z.boolean().optional(),
});
export type GroundSource = z.infer<typeof GroundSourceSchema>;

export const RasterEntrySchema = z.object({
  name: z.enum(['dtm', 'dsm', 'ortho']),
  version: z.string().regex(/^[a-z0-9-]{1,128}$/),
  width: z.number().int().positive(),
  height: z.number().int().positive(),
  /** Cell size in the dataset's units. */
  resolution: z.number().positive(),
  /** Grid corner: west edge, north edge. */
  x0: z.number(),
  y1: z.number(),
  bounds: z.tuple([z.number(), z.number(), z.number(), z.number()]),
  wgs84: z.tuple([z.number(), z.number(), z.number(), z.number()]).nullable(),
  heightRange: z.tuple([z.number(), z.number()]).optional(),
  ground: GroundSourceSchema,
  file: z.string().regex(/^(dtm|dsm|ortho)\.tif$/),
  bytes: z.number().int().nonnegative(),
  /** Build time of this product (gap filling and encoding; the shared read is in `readMs`), ms. */
  buildMs: z.number().nonnegative(),
  readMs: z.number().nonnegative(),
  points: z.number().int().nonnegative(),
  createdAt: z.string(),
});
export type RasterEntry = z.infer<typeof RasterEntrySchema>;

export const RasterIndexSchema = z.object({
  datasetId: z.string(),
  datasetDir: z.string(),
  products: z.array(RasterEntrySchema),
});
export type RasterIndex = z.infer<typeof RasterIndexSchema>;

const folderName = (e: { name: string; version: string }): string => `${e.name}@${e.version}`;

/** `rasters/` of a dataset version. */
export const rastersDir = (store: Store, meta: DatasetMeta): string => path.join(store.layout.dataset(meta.dir), RASTERS_DIR);

/** The stored GeoTIFF of an entry. */
export const rasterFile = (store: Store, meta: DatasetMeta, e: RasterEntry): string => path.join(rastersDir(store, meta), folderName(e), e.file);

/** The current rasters of a dataset version; an empty index when it has none (or its index is unreadable). */
export function readRasterIndex(store: Store, meta: DatasetMeta): RasterIndex {
  const empty: RasterIndex = { datasetId: meta.id, datasetDir: meta.dir, products: [] };
  let text: string;
  try { text = fs.readFileSync(path.join(rastersDir(store, meta), INDEX), 'utf8'); } catch { return empty; }
  const r = RasterIndexSchema.safeParse(JSON.parse(text));
  return r.success && r.data.datasetDir === meta.dir ? r.data : empty;
}

/** A fresh build id (pid first: a dead writer's folders are recognised) and a work folder under the store's tmp/. */
export function beginRasters(store: Store): { version: string; workDir: string } {
  const version = `${process.pid}-${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
  const workDir = path.join(store.layout.tmp, `${version}-rasters`);
  fs.mkdirSync(workDir, { recursive: true });
  return { version, workDir };
}

/** Where a product's file goes in a work folder. */
export function workFile(workDir: string, e: Pick<RasterEntry, 'name' | 'version' | 'file'>): string {
  const dir = path.join(workDir, folderName(e));
  fs.mkdirSync(dir, { recursive: true });
  return path.join(dir, e.file);
}

/**
 * Publishes the products built in `workDir` (one folder per entry): moved into the dataset version's
 * `rasters/`, then the index replaced in one rename, keeping the current entries of products not rebuilt.
 * Fails, leaving the current rasters as they were, when the dataset was re-ingested or deleted meanwhile.
 */
export function publishRasters(store: Store, meta: DatasetMeta, workDir: string, entries: RasterEntry[]): RasterIndex {
  const now = store.getDataset(meta.id);
  if (!now) throw new Error(`dataset "${meta.id}" was deleted while its rasters were computed; nothing was stored`);
  if (now.dir !== meta.dir) throw new Error(`dataset "${meta.id}" was re-ingested while its rasters were computed; nothing was stored (run again)`);
  const dir = rastersDir(store, meta);
  fs.mkdirSync(dir, { recursive: true });
  const old = readRasterIndex(store, meta);
  const moved: string[] = [];
  try {
    for (const e of entries) {
      const to = path.join(dir, folderName(e));
      fs.renameSync(path.join(workDir, folderName(e)), to);
      moved.push(to);
    }
    const built = new Set(entries.map((e) => e.name));
    const index: RasterIndex = {
      datasetId: meta.id, datasetDir: meta.dir,
      products: [...old.products.filter((e) => !built.has(e.name)), ...entries].sort((a, b) => a.name.localeCompare(b.name)),
    };
    const tmp = path.join(dir, `.${INDEX}.${process.pid}.${Math.random().toString(36).slice(2)}`);
    fs.writeFileSync(tmp, JSON.stringify(index, null, 1));
    fs.renameSync(tmp, path.join(dir, INDEX));
    removeUnreferenced(dir, index);
    fs.rmSync(workDir, { recursive: true, force: true });
    return index;
  } catch (e) {
    for (const m of moved) fs.rmSync(m, { recursive: true, force: true });
    throw e;
  }
}

/** Product folders no index names: replaced ones, and those of writers that died (never a live writer's). */
function removeUnreferenced(dir: string, index: RasterIndex): void {
  const keep = new Set(index.products.map(folderName));
  for (const name of fs.readdirSync(dir)) {
    if (name === INDEX || name.startsWith('.') || keep.has(name)) continue;
    const pid = Number(/@(\d+)-/.exec(name)?.[1]);
    if (pid && pid !== process.pid && processAlive(pid)) continue;
    fs.rmSync(path.join(dir, name), { recursive: true, force: true });
  }
}
