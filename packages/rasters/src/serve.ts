/**
 * What a server needs of the stored rasters (framework-free: the HTTP routes are in @vantage/tiles): the
 * listing in the agreed shape, and the rasters decoded from their GeoTIFFs with what tiles are drawn from
 * (hillshade, nearest-filled DTM), kept in memory LRU by bytes — a decoded raster serves every tile of it.
 */
import fs from 'node:fs';
import type { DatasetMeta, Store } from '@vantage/store';
import { groundIsStale } from './build.ts';
import { rasterCrs } from './crs.ts';
import { decodeGeoTiff } from './geotiff.ts';
import { readRasterIndex, rasterFile, type RasterEntry } from './stored.ts';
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

export class RasterService {
  private readonly loaded = new Map<string, { r: Promise<LoadedRaster>; bytes: number }>();
  private bytes = 0;

  constructor(readonly store: Store, private readonly maxBytes = 256 * 2 ** 20) {}

  /** The current entries of a dataset version. */
  entries(meta: DatasetMeta): RasterEntry[] {
    return readRasterIndex(this.store, meta).products;
  }

  /** The agreed listing; URLs are absolute paths under `base` (default /api). */
  list(meta: DatasetMeta, base = '/api'): RasterList {
    const entries = this.entries(meta);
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
    const e = this.entries(meta).find((x) => x.name === name);
    if (!e) return undefined;
    return version === undefined || e.version === version ? e : null;
  }

  /** The stored GeoTIFF file of an entry. */
  file(meta: DatasetMeta, e: RasterEntry): string {
    return rasterFile(this.store, meta, e);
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
    const r = fs.promises.readFile(this.file(meta, e)).then((buf) => {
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
