/**
 * Context rasters of a dataset (@vantage/rasters, built by writers.rasters / pipelines/context.json): the
 * listing, the GeoTIFF downloads, web-mercator XYZ PNG tiles and Cesium heightmap terrain tiles of the DTM,
 * with the dataset's rights (a dataset the caller may not view is a 404; answers about non-public datasets
 * are cacheable by the browser only). Tile URLs carry the raster's version and are immutable; a version
 * that is no longer current answers 404 `stale_version` with the current one.
 *
 * Drawn tiles are cached in memory, LRU by bytes (PNG 32 MiB; terrain 16 KiB each, 8 MiB); the decoded
 * rasters they are drawn from are kept by the RasterService (256 MiB). In cluster mode (a store with a storage
 * backend) the index and the GeoTIFFs are objects of the shared storage (RasterService's `…Async` reads): the
 * same answers, bytes and headers on every replica.
 */
import fs from 'node:fs';
import os from 'node:os';
import { z } from 'zod';
import { HttpError, route, type AnyRoute } from '@vantage/access/http';
import { RasterService, renderTile, terrainTile, tilePng, TILE_SIZE, type RasterEntry } from '@vantage/rasters';
import { DATASET_ID_RE, VERSION_RE, type DatasetMeta } from '@vantage/store';
import { IMMUTABLE, REVALIDATE, type TileContext } from '../context.ts';
import { ByteLru, cachedImmutable } from '../http.ts';
import { DatasetParams, described } from '../schemas.ts';

const Id = z.string().regex(DATASET_ID_RE, 'a dataset id is lowercase letters, digits and "-", at most 64 characters');
const Version = z.string().regex(VERSION_RE, 'a version is lowercase letters, digits and "-"');
const Name = z.enum(['dtm', 'dsm', 'ortho'], { error: 'a raster is dtm, dsm or ortho' });
const int = (max: number, what: string) => z.string().regex(/^\d{1,8}$/, `${what} must be a non-negative integer`).transform(Number).pipe(z.number().int().max(max, `${what} must be at most ${max}`));
const Z = int(24, 'z');

const FileParams = z.object({ id: Id, name: Name });
const TileParams = z.object({ id: Id, version: Version, name: Name, z: Z, x: int(2 ** 25, 'x'), y: int(2 ** 24, 'y') });
const TerrainParams = z.object({ id: Id, version: Version, z: int(22, 'z'), x: int(2 ** 24, 'x'), y: int(2 ** 23, 'y') });

export function rasterRoutes(t: TileContext, pngCacheBytes = 32 * 2 ** 20): AnyRoute[] {
  const rasters = new RasterService(t.store);
  const pngs = new ByteLru<Buffer>(pngCacheBytes, 2 ** 20);
  const terrain = new ByteLru<Buffer>(8 * 2 ** 20, 2 ** 20);
  let transparent: Promise<Buffer> | null = null;

  /** The current entry of a product at the version a URL names (404s otherwise). */
  const entryAt = async (meta: DatasetMeta, name: string, version: string): Promise<RasterEntry> => {
    const e = await rasters.entryAsync(meta, name, version);
    if (e === undefined) throw new HttpError(404, 'raster_not_found', `dataset "${meta.id}" has no ${name} raster (build it with pipelines/context.json)`);
    if (e === null) throw new HttpError(404, 'stale_version', `version ${version} of the ${name} raster of dataset "${meta.id}" is not the current one; reload the rasters list`, { current: (await rasters.entryAsync(meta, name))!.version });
    return e;
  };

  /** The decoded raster; one replaced between the index read and the file read is a 404 (the next request finds the new one). */
  const load = (meta: DatasetMeta, e: RasterEntry) => rasters.load(meta, e).catch(async (err: NodeJS.ErrnoException) => {
    if (err.code === 'ENOENT') throw new HttpError(404, 'stale_version', `the ${e.name} raster of dataset "${meta.id}" was just replaced; reload the rasters list`, { current: (await rasters.entryAsync(meta, e.name))?.version ?? null });
    throw err;
  });

  return [
    route({
      method: 'get', path: '/api/datasets/:id/rasters',
      summary: 'The context rasters of a dataset (DTM, DSM, orthophoto): size, resolution, CRS, bounds, WGS84 box, height range, and the URLs of the GeoTIFF, the XYZ tiles and (DTM) the terrain tiles; an empty list when none were built',
      tags: ['tiles'], auth: 'public', params: DatasetParams,
      responses: { 200: described('{ rasters: [...], source?: { ground } }'), 404: described('no such dataset, or not visible to the caller') },
      async handler({ req, res, params: { id } }) {
        const e = await t.dataset(id, req);
        res.setHeader('Cache-Control', t.scoped(id, REVALIDATE, req));
        return rasters.listAsync(e.meta);
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/rasters/:name.tif',
      summary: 'A context raster of the dataset as GeoTIFF (current version; Float32 heights with GDAL_NODATA, or RGBA bytes; deflate), as a download',
      tags: ['tiles'], auth: 'public', params: FileParams,
      responses: { 200: described('the GeoTIFF (image/tiff, attachment)'), 304: described('not modified'), 404: described('no such dataset or raster, or not visible to the caller') },
      async handler({ req, res, params: p, next }) {
        const meta = (await t.dataset(p.id, req)).meta;
        const e = await rasters.entryAsync(meta, p.name);
        if (!e) throw new HttpError(404, 'raster_not_found', `dataset "${p.id}" has no ${p.name} raster (build it with pipelines/context.json)`);
        if (cachedImmutable(req, res, `"${e.version}-${e.name}-tif"`, t.scoped(p.id, REVALIDATE, req))) return;
        const attachment = (): void => {
          res.statusCode = 200;
          res.setHeader('Content-Type', 'image/tiff');
          res.setHeader('Content-Length', e.bytes);
          res.setHeader('Content-Disposition', `attachment; filename="${meta.id}-${e.name}.tif"`);
        };
        if (rasters.shared) {
          // Cluster mode: the product's object, whole (a replaced one: as the embedded server's ENOENT below).
          const buf = await rasters.bytesOf(meta, e).catch((err: NodeJS.ErrnoException) => {
            if (err.code === 'ENOENT') throw new HttpError(404, 'raster_not_found', `the ${p.name} raster of dataset "${p.id}" was just replaced; ask again`);
            throw err;
          });
          attachment();
          res.end(buf);
          return undefined;
        }
        const file = rasters.file(meta, e);
        const s = fs.createReadStream(file);
        s.once('open', () => {
          attachment();
          s.pipe(res);
        });
        // Replaced between the index read and the open: the caller asks again and gets the new one.
        s.once('error', (err) => next((err as NodeJS.ErrnoException).code === 'ENOENT' ? new HttpError(404, 'raster_not_found', `the ${p.name} raster of dataset "${p.id}" was just replaced; ask again`) : err));
        return undefined;
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/rasters/:name/tiles/:z/:x/:y.png',
      summary: 'A web-mercator XYZ tile (256 × 256 PNG) of a context raster: the DTM / DSM as shaded relief, the orthophoto in colour; transparent outside the data; immutable',
      tags: ['tiles'], auth: 'public', params: TileParams,
      responses: {
        200: described('the tile (image/png)'), 304: described('not modified'), 400: described('x or y outside zoom level z'),
        404: described('no such dataset or raster, or not visible to the caller; stale_version: not the current version (error.current)'),
      },
      async handler({ req, res, params: p }) {
        const meta = (await t.dataset(p.id, req)).meta;
        if (p.x >= 2 ** p.z || p.y >= 2 ** p.z) throw new HttpError(400, 'bad_request', `invalid path: tile ${p.x}/${p.y} is outside zoom level ${p.z} (x and y below ${2 ** p.z})`);
        const e = await entryAt(meta, p.name, p.version);
        if (cachedImmutable(req, res, `"${e.version}-${e.name}-${p.z}-${p.x}-${p.y}"`, t.scoped(p.id, IMMUTABLE, req))) return;
        const key = `${meta.id}/${e.name}/${e.version}/${p.z}/${p.x}/${p.y}`;
        let png = pngs.get(key);
        if (!png) {
          const rgba = renderTile(await load(meta, e), p.z, p.x, p.y);
          png = rgba.some((v, i) => (i & 3) === 3 && v !== 0) ? await tilePng(rgba) : await (transparent ??= tilePng(new Uint8Array(TILE_SIZE * TILE_SIZE * 4)));
          pngs.set(key, png);
        }
        res.statusCode = 200;
        res.setHeader('Content-Type', 'image/png');
        res.setHeader('Content-Length', png.length);
        res.end(png);
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/rasters/dtm/terrain/:z/:x/:y.f32',
      summary: 'A Cesium heightmap terrain tile of the DTM (GeographicTilingScheme: 2 × 1 tiles at level 0, y from the north): 65 × 65 little-endian float32 heights in metres, rows from the north-west corner; outside the DTM the nearest DTM value; immutable',
      tags: ['tiles'], auth: 'public', params: TerrainParams,
      responses: {
        200: described('the heights (application/octet-stream, 16900 bytes)'), 304: described('not modified'), 400: described('x or y outside level z'),
        404: described('no_data: the tile does not meet the DTM; no such dataset or DTM, or not visible to the caller; stale_version (error.current)'),
      },
      async handler({ req, res, params: p }) {
        const meta = (await t.dataset(p.id, req)).meta;
        if (p.x >= 2 ** (p.z + 1) || p.y >= 2 ** p.z) throw new HttpError(400, 'bad_request', `invalid path: terrain tile ${p.x}/${p.y} is outside level ${p.z} (x below ${2 ** (p.z + 1)}, y below ${2 ** p.z})`);
        const e = await entryAt(meta, 'dtm', p.version);
        const key = `${meta.id}/${e.version}/${p.z}/${p.x}/${p.y}`;
        let buf = terrain.get(key);
        if (!buf) {
          const h = terrainTile(await load(meta, e), p.z, p.x, p.y);
          if (!h) throw new HttpError(404, 'no_data', `terrain tile ${p.z}/${p.x}/${p.y} does not meet the DTM of dataset "${p.id}"`);
          buf = Buffer.from(h.buffer, h.byteOffset, h.byteLength);
          if (os.endianness() === 'BE') buf.swap32(); // the format is little-endian whatever the server's CPU
          terrain.set(key, buf);
        }
        if (cachedImmutable(req, res, `"${e.version}-terrain-${p.z}-${p.x}-${p.y}"`, t.scoped(p.id, IMMUTABLE, req))) return;
        res.statusCode = 200;
        res.setHeader('Content-Type', 'application/octet-stream');
        res.setHeader('Content-Length', buf.length);
        res.end(buf);
      },
    }),
  ];
}
