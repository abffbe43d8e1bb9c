/**
 * What a server needs of the stored rasters (framework-free: the HTTP routes are in @vantage/tiles): the
 * listing in the agreed shape, and the rasters decoded from their GeoTIFFs with what tiles are drawn from
 * (hillshade, nearest-filled DTM), kept in memory LRU by bytes — a decoded raster serves every tile of it.
 *
 * On a store with a storage backend (cluster mode) the `…Async` methods read the index object of the shared
 * storage, kept here for INDEX_TTL_MS (another host's build shows within that, as the catalog refresh shows
 * its datasets), and the GeoTIFFs from their objects; the synchronous ones are for the embedded store.
 */
import type { DatasetMeta, Store } from '@vantage/store';
import { groundIsStale } from './build.ts';
import { rasterCrs } from './crs.ts';
import { decodeGeoTiff } from './geotiff.ts';
import { readRasterFile, readRasterIndex, readRasterIndexAsync, rasterFile, type RasterEntry, type RasterIndex } from './stored.ts';
import { hillshade, loadedBytes, nearestFill, type LoadedRaster } from './tiles.ts';

/** One raster as `GET /api/datasets/:id/rasters` lists it. */
export interface RasterListing {
  name: 'dtm' | 'dsm' | 'ortho';
  version: string;
  width: number;
  height: number;
  resolution: number;
  crs: string | null;
  bounds: [number, number, number, number];
  wgs84: [number, number, number, number] | null;
  heightRange?: [number, number];
  geotiff: string;
  tiles: string;
  terrain?: string;
  /** Made from another ground source than the one it would be made from now (rebuild to refresh). */
  stale: boolean;
}

export interface RasterList { rasters: RasterListing[]; source?: { ground: string } }

const crsName = (meta: DatasetMeta): string | null => (meta.crs.epsg ? `EPSG:${meta.crs.epsg}` : meta.crs.wkt ?? null);

/**
 * How long a server keeps a shared index (cluster mode) before reading it again: one GET per dataset and
 * second at most, however many tiles are asked; a rebuild on another host is seen within it (the catalog
 * copies refresh every second too).
 */
export const INDEX_TTL_MS = 1000;

export class RasterService {
  private readonly loaded = new Map<string, { r: Promise<LoadedRaster>; bytes: number }>();
  private bytes = 0;
  /** Cluster mode: the shared indexes read lately, by dataset version. */
  private readonly indexes = new Map<string, { at: number; p: Promise<RasterIndex> }>();

  constructor(readonly store: Store, private readonly maxBytes = 256 * 2 ** 20) {}

  /** Whether the rasters are objects of a storage backend (then only the `…Async` methods answer). */
  get shared(): boolean {
    return !!this.store.storage;
  }

  /** The current entries of a dataset version (embedded store). */
  entries(meta: DatasetMeta): RasterEntry[] {
    return readRasterIndex(this.store, meta).products;
  }

  /** The current entries of a dataset version, on any store (cluster mode: the shared index, at most INDEX_TTL_MS old). */
  async entriesAsync(meta: DatasetMeta): Promise<RasterEntry[]> {
    if (!this.store.storage) return this.entries(meta);
    const now = Date.now();
    const hit = this.indexes.get(meta.dir);
    if (hit && now - hit.at < INDEX_TTL_MS) return (await hit.p).products;
    if (this.indexes.size >= 1000) for (const [k, v] of this.indexes) if (now - v.at >= INDEX_TTL_MS) this.indexes.delete(k);
    const p = readRasterIndexAsync(this.store, meta);
    this.indexes.set(meta.dir, { at: now, p });
    p.catch(() => { if (this.indexes.get(meta.dir)?.p === p) this.indexes.delete(meta.dir); });
    return (await p).products;
  }

  /** Forgets the shared index of a version (a product it named is gone: the next read asks again). */
  forget(meta: DatasetMeta): void {
    this.indexes.delete(meta.dir);
  }

  /** The agreed listing; URLs are absolute paths under `base` (default /api). Embedded store. */
  list(meta: DatasetMeta, base = '/api'): RasterList {
    return this.listing(meta, this.entries(meta), base);
  }

  /** The agreed listing, on any store. */
  async listAsync(meta: DatasetMeta, base = '/api'): Promise<RasterList> {
    return this.listing(meta, await this.entriesAsync(meta), base);
  }

  private listing(meta: DatasetMeta, entries: RasterEntry[], base: string): RasterList {
    const ds = `${base}/datasets/${meta.id}`;
    const rasters = entries.map((e): RasterListing => ({
      name: e.name, version: e.version, width: e.width, height: e.height, resolution: e.resolution, crs: crsName(meta),
      bounds: e.bounds, wgs84: e.wgs84, ...(e.heightRange ? { heightRange: e.heightRange } : {}),
      geotiff: `${ds}/rasters/${e.name}.tif`,
      tiles: `${ds}/v/${e.version}/rasters/${e.name}/tiles/{z}/{x}/{y}.png`,
      ...(e.name === 'dtm' ? { terrain: `${ds}/v/${e.version}/rasters/dtm/terrain/{z}/{x}/{y}.f32` } : {}),
      stale: groundIsStale(this.store, meta, e.ground),
    }));
    const dtm = entries.find((e) => e.name === 'dtm') ?? entries[0];
    return { rasters, ...(dtm ? { source: { ground: dtm.ground.ground } } : {}) };
  }

  /** The current entry of a product, if that is the version asked for (undefined: no such product; null: another version). */
  entry(meta: DatasetMeta, name: string, version?: string): RasterEntry | null | undefined {
    return pick(this.entries(meta), name, version);
  }

  /** `entry` on any store. */
  async entryAsync(meta: DatasetMeta, name: string, version?: string): Promise<RasterEntry | null | undefined> {
    return pick(await this.entriesAsync(meta), name, version);
  }

  /** The stored GeoTIFF file of an entry (embedded store). */
  file(meta: DatasetMeta, e: RasterEntry): string {
    return rasterFile(this.store, meta, e);
  }

  /** The stored GeoTIFF of an entry, whole, on any store; one replaced meanwhile is an ENOENT error (and its index is read again next time). */
  async bytesOf(meta: DatasetMeta, e: RasterEntry): Promise<Buffer> {
    try {
      return await readRasterFile(this.store, meta, e);
    } catch (err) {
      if ((err as NodeJS.ErrnoException).code === 'ENOENT') this.forget(meta);
      throw err;
    }
  }

  /** A raster decoded for tiles (cached). */
  load(meta: DatasetMeta, e: RasterEntry): Promise<LoadedRaster> {
    const key = `${meta.id}/${e.name}/${e.version}`;
    const hit = this.loaded.get(key);
    if (hit) {
      this.loaded.delete(key);
      this.loaded.set(key, hit);
      return hit.r;
    }
    const r = this.bytesOf(meta, e).then((buf) => {
      const d = decodeGeoTiff(buf, `${e.name} of dataset "${meta.id}"`);
      const grid = { x0: e.x0, y1: e.y1, cell: e.resolution, nx: e.width, ny: e.height };
      const l: LoadedRaster = { name: e.name, grid, crs: rasterCrs(meta), wgs84: e.wgs84, data: d.data, ...(e.heightRange ? { heightRange: e.heightRange } : {}) };
      // A geographic CRS has its cells in degrees and heights in metres: the shading needs one unit.
      const lat = l.wgs84 ? ((l.wgs84[1] + l.wgs84[3]) / 2) * (Math.PI / 180) : 0;
      if (d.kind === 'float32') l.shade = hillshade(d.data, grid, l.crs.geographic ? 111_320 * Math.cos(lat) : 1);
      if (e.name === 'dtm' && d.kind === 'float32') l.filled = nearestFill(d.data, grid);
      const slot = this.loaded.get(key);
      if (slot) { slot.bytes = loadedBytes(l); this.bytes += slot.bytes; this.evict(); }
      return l;
    });
    this.loaded.set(key, { r, bytes: 0 });
    r.catch(() => this.loaded.delete(key));
    return r;
  }

  private evict(): void {
    for (const [k, v] of this.loaded) {
      if (this.bytes <= this.maxBytes || this.loaded.size <= 1) break;
      this.loaded.delete(k);
      this.bytes -= v.bytes;
    }
  }
}

function pick(entries: RasterEntry[], name: string, version?: string): RasterEntry | null | undefined {
  const e = entries.find((x) => x.name === name);
  if (!e) return undefined;
  return version === undefined || e.version === version ? e : null;
}
