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
 *
 * With a storage backend (cluster mode, `store.storage`) the same names are object keys (@vantage/store
 * `StoreKeys.rasters…`): each product's GeoTIFF is uploaded as an immutable object, then `index.json` is PUT
 * as one object (S3 replaces it whole: a reader on any host sees the old set or the new one), then the objects
 * of the products it replaced are deleted. The index is the one mutable object of a dataset version: it is
 * read past the servers' cache of immutable objects (`uncached`). Under the version's key prefix, the rasters
 * go with the version's objects when it is deleted or replaced by a re-ingest.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { StoreKeys, processAlive, type DatasetMeta, type Store } from '@vantage/store';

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

/** The current rasters of a dataset version; an empty index when it has none (or its index is unreadable). Embedded store only: see readRasterIndexAsync. */
export function readRasterIndex(store: Store, meta: DatasetMeta): RasterIndex {
  if (store.storage) throw new Error(`rasters of dataset "${meta.id}": the store keeps them in ${store.storage.url}; read them with readRasterIndexAsync`);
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
  if (store.storage) throw new Error(`rasters of dataset "${meta.id}": the store keeps them in ${store.storage.url}; publish them with publishRastersAsync`);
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

/** The storage of a store with a backend. */
type Storage = NonNullable<Store['storage']>;

/**
 * The storage past its in-memory cache (@vantage/storage `cachedBlobStore` keeps whole objects forever, for
 * immutable keys): the index is replaced in place, so a cached copy would never show the next build. The
 * GeoTIFFs are read past it too: a server decodes each once (RasterService keeps the decoded raster, the
 * routes the drawn tiles), so a cached copy of the file would only push node payloads out of that cache.
 */
export function uncached(storage: Storage): Storage {
  return (storage as Storage & { inner?: Storage }).inner ?? storage;
}

const isNotFound = (e: unknown): boolean => (e as Error).name === 'BlobNotFoundError' || (e as NodeJS.ErrnoException).code === 'ENOENT';

/** An index object's text as an index of this version (empty when it is not one: as the embedded reader). */
function parseIndex(text: string, meta: DatasetMeta): RasterIndex {
  let json: unknown;
  try { json = JSON.parse(text); } catch { return { datasetId: meta.id, datasetDir: meta.dir, products: [] }; }
  const r = RasterIndexSchema.safeParse(json);
  return r.success && r.data.datasetDir === meta.dir ? r.data : { datasetId: meta.id, datasetDir: meta.dir, products: [] };
}

/**
 * The current rasters of a dataset version, on any store: the embedded one's `index.json` file (readRasterIndex),
 * or the index object of the storage backend, read uncached. An unreachable storage is an error naming the key.
 */
export async function readRasterIndexAsync(store: Store, meta: DatasetMeta): Promise<RasterIndex> {
  if (!store.storage) return readRasterIndex(store, meta);
  const key = StoreKeys.rastersIndex(meta.dir);
  let buf: Buffer;
  try {
    buf = await uncached(store.storage).get(key);
  } catch (e) {
    if (isNotFound(e)) return { datasetId: meta.id, datasetDir: meta.dir, products: [] };
    throw new Error(`rasters of dataset "${meta.id}": reading ${key} from ${store.storage.url} failed: ${(e as Error).message}`);
  }
  return parseIndex(buf.toString('utf8'), meta);
}

/** The stored GeoTIFF of an entry, whole: the embedded store's file, or its object (a replaced one: an ENOENT error). */
export async function readRasterFile(store: Store, meta: DatasetMeta, e: RasterEntry): Promise<Buffer> {
  if (!store.storage) return fs.promises.readFile(rasterFile(store, meta, e));
  const key = StoreKeys.rasterFile(meta.dir, folderName(e), e.file);
  try {
    return await uncached(store.storage).get(key);
  } catch (err) {
    if (!isNotFound(err)) throw err;
    throw Object.assign(new Error(`the ${e.name} raster of dataset "${meta.id}" (${key}) is gone: it was replaced`), { code: 'ENOENT' });
  }
}

/** The dataset's current version, read after the shared catalog caught up: the same errors as publishRasters. */
async function assertCurrent(store: Store, meta: DatasetMeta): Promise<void> {
  await store.refresh();
  const now = store.getDataset(meta.id);
  if (!now) throw new Error(`dataset "${meta.id}" was deleted while its rasters were computed; nothing was stored`);
  if (now.dir !== meta.dir) throw new Error(`dataset "${meta.id}" was re-ingested while its rasters were computed; nothing was stored (run again)`);
}

/**
 * Objects no index names that were not replaced by this publication are left by builds that died between their
 * upload and their index PUT — or belong to a build on another host uploading right now (its pid says nothing
 * here). Versions start with the build's pid and its start time (beginRasters): those older than this are
 * removed. A build's upload follows its encoding within seconds to minutes; 6 h leaves any live one alone.
 */
const LEFTOVER_MS = 6 * 3600_000;

const versionTime = (folder: string): number => {
  const t = /@\d+-([0-9a-z]+)-/.exec(folder)?.[1];
  return t ? parseInt(t, 36) : NaN;
};

/**
 * publishRasters on any store. With a storage backend: the products' GeoTIFFs uploaded as immutable objects,
 * then the index PUT as one object (keeping the current entries of products not rebuilt), then the objects of
 * the products it replaced (and old leftovers) deleted. A failure before the index PUT removes what was
 * uploaded and leaves the current rasters as they were; so does a dataset re-ingested or deleted meanwhile.
 */
export async function publishRastersAsync(store: Store, meta: DatasetMeta, workDir: string, entries: RasterEntry[]): Promise<RasterIndex> {
  if (!store.storage) return publishRasters(store, meta, workDir, entries);
  const storage = store.storage;
  const uploaded: string[] = [];
  let index!: RasterIndex;
  let old!: RasterIndex;
  try {
    await assertCurrent(store, meta);
    old = await readRasterIndexAsync(store, meta);
    // Every upload ended before any clean-up: a failed one must not leave the others landing after it.
    const puts = await Promise.allSettled(entries.map(async (e) => {
      const key = StoreKeys.rasterFile(meta.dir, folderName(e), e.file);
      uploaded.push(key);
      await storage.putFile(key, path.join(workDir, folderName(e), e.file));
    }));
    const failed = puts.find((p): p is PromiseRejectedResult => p.status === 'rejected');
    if (failed) throw failed.reason;
    // Deleted or re-ingested during the upload: its objects are going (or gone); ours with them.
    await assertCurrent(store, meta);
    const built = new Set(entries.map((e) => e.name));
    index = {
      datasetId: meta.id, datasetDir: meta.dir,
      products: [...old.products.filter((e) => !built.has(e.name)), ...entries].sort((a, b) => a.name.localeCompare(b.name)),
    };
    await uncached(storage).put(StoreKeys.rastersIndex(meta.dir), Buffer.from(JSON.stringify(index, null, 1)));
  } catch (e) {
    // A PUT whose answer was lost may have replaced the index all the same: then the objects are named, and stay.
    const named = await readRasterIndexAsync(store, meta).then((i) => i.products.some((p) => entries.some((x) => x.version === p.version)), () => true);
    if (!named) await Promise.all(uploaded.map((k) => storage.delete(k).catch(() => {})));
    throw e;
  } finally {
    fs.rmSync(workDir, { recursive: true, force: true });
  }
  // The version removed between the last check and the PUT: its prefix was deleted before our objects came.
  if (!(await store.refresh().then(() => store.getDataset(meta.id)?.dir === meta.dir, () => true))) {
    await storage.deletePrefix(StoreKeys.rasters(meta.dir)).catch(() => {});
    throw new Error(`dataset "${meta.id}" was deleted or re-ingested while its rasters were stored; nothing was kept`);
  }
  await removeUnreferencedObjects(storage, meta, old, index).catch((e: Error) =>
    console.warn(`vantage rasters: replaced rasters of dataset "${meta.id}" were not all removed from ${storage.url} (nothing refers to them): ${e.message}`));
  return index;
}

/** Objects under the version's rasters prefix no index names: the replaced products', and old leftovers. */
async function removeUnreferencedObjects(storage: Storage, meta: DatasetMeta, old: RasterIndex, index: RasterIndex): Promise<void> {
  const prefix = StoreKeys.rasters(meta.dir);
  const keep = new Set(index.products.map(folderName));
  const replaced = new Set(old.products.map(folderName).filter((f) => !keep.has(f)));
  const doomed: string[] = [];
  for await (const o of storage.list(prefix)) {
    const folder = o.key.slice(prefix.length).split('/')[0];
    if (o.key === StoreKeys.rastersIndex(meta.dir) || keep.has(folder)) continue;
    if (replaced.has(folder) || Date.now() - versionTime(folder) > LEFTOVER_MS) doomed.push(o.key);
  }
  for (const k of doomed) await storage.delete(k);
}
