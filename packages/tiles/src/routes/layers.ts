/**
 * Attribute layers: a node's columns (vpl1, stored brotli-compressed), negotiated and cached like node payloads,
 * and the change regions a plan stored with the layer (regions.geojson in its folder).
 */
import fs from 'node:fs';
import path from 'node:path';
import { HttpError, route, type AnyRoute } from '@vantage/access/http';
import { IMMUTABLE, type TileContext } from '../context.ts';
import { LAYER_CONTENT_TYPE } from '../documents.ts';
import { cachedImmutable, chooseCoding } from '../http.ts';
import { LayerNodeParams, LayerParams, described } from '../schemas.ts';
import { BlobNotFoundError } from '@vantage/storage';
import { StoreKeys } from '@vantage/store';

/** A file (or object) removed since the lookup: ENOENT in the store folder, BlobNotFoundError in object storage. */
const isGone = (err: Error): boolean => err instanceof BlobNotFoundError || (err as NodeJS.ErrnoException).code === 'ENOENT';


export function layerRoutes(t: TileContext): AnyRoute[] {
  const { store } = t;
  /** The layer of a dataset the caller may see, at the version asked for (404s name what is missing). */
  const layerAt = async (req: Parameters<TileContext['dataset']>[1], p: { id: string; version: string; layer: string }) => {
    const e = await t.dataset(p.id, req);
    const layer = e.layer(p.layer);
    if (!layer) {
      const names = e.layers().map((l) => l.name);
      throw new HttpError(404, 'layer_not_found', `dataset "${p.id}" has no layer "${p.layer}"${names.length ? ` (layers: ${names.join(', ')})` : ''}`);
    }
    if (p.version !== layer.version) {
      throw new HttpError(404, 'stale_version', `version ${p.version} of layer "${p.layer}" of dataset "${p.id}" is not the current one; reload the dataset metadata`, { current: layer.version });
    }
    return { e, layer };
  };
  return [
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/layers/:layer/nodes/:key', summary: 'A node\'s columns of an attribute layer (vpl1); immutable', tags: ['tiles'], auth: 'public',
      params: LayerNodeParams,
      responses: {
        200: described('the columns'), 204: described('the layer holds no values for this node'), 304: described('not modified'), 400: described('invalid parameter'),
        404: described('no such dataset, layer or node, or not visible to the caller; stale_version: not the layer\'s current version (error.current)'),
      },
      async handler({ req, res, params: p, next }) {
        const { e, layer } = await layerAt(req, p);
        const node = e.node(p.key);
        if (!node) throw new HttpError(404, 'node_not_found', `dataset "${p.id}" has no node ${p.key}`);
        if (cachedImmutable(req, res, `"${layer.version}-${layer.name}-${p.key}"`, t.scoped(p.id, IMMUTABLE, req))) return;
        const rec = store.layerNodeRecord(layer, p.key);
        if (!rec || rec.byteSize === 0) {
          // The layer holds no values for this node (outside its bbox / maxLevel, or a node without points).
          res.statusCode = 204;
          res.end();
          return;
        }
        const coding = chooseCoding(req.headers['accept-encoding']);
        const send = (buf: Buffer, encoding?: string): void => {
          res.statusCode = 200;
          res.setHeader('Content-Type', LAYER_CONTENT_TYPE);
          if (encoding) res.setHeader('Content-Encoding', encoding);
          res.setHeader('Content-Length', buf.length);
          res.end(buf);
        };
        const cacheKey = `${e.version}/L/${layer.version}/${coding}/${p.key}`;
        const hit = coding === 'br' ? undefined : t.transcoded.get(cacheKey);
        if (hit) return send(hit, coding === 'gzip' ? 'gzip' : undefined);
        const read = (cb: (err: Error | null, buf?: Buffer) => void): void => {
          if (!store.storage) return readRange(store.layerFile(layer), rec.byteOffset, rec.byteSize, cb);
          // Object storage (cluster mode): the layer version's own object, through the store's cache.
          store.readLayerPayloadAsync(layer, rec).then((buf) => process.nextTick(cb, null, buf), (err) => process.nextTick(cb, err));
        };
        read((err, stored) => {
          if (err) {
            // Replaced (and its files removed) since the lookup: the client's version is stale now.
            const now = store.getLayer(p.id, p.layer);
            if (isGone(err) && now?.version !== layer.version) {
              return next(new HttpError(404, now ? 'stale_version' : 'layer_not_found', `layer "${p.layer}" of dataset "${p.id}" was replaced; reload the dataset metadata`, now ? { current: now.version } : {}));
            }
            return next(err);
          }
          if (coding === 'br') return send(stored!, 'br');
          t.transcode(stored!, coding, cacheKey, send, next);
        });
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/layers/:layer/regions', summary: 'The change regions stored with a layer (GeoJSON FeatureCollection in the dataset\'s CRS); immutable', tags: ['tiles'], auth: 'public',
      params: LayerParams,
      responses: {
        200: described('the regions (application/geo+json)'), 304: described('not modified'), 400: described('invalid parameter'),
        404: described('no such dataset or layer, not visible to the caller, or a layer without regions (regions_not_found); stale_version: not the layer\'s current version (error.current)'),
      },
      async handler({ req, res, params: p, next }) {
        const { layer } = await layerAt(req, p);
        const product = store.layerProductFile(layer, 'regions');
        if (!product) throw new HttpError(404, 'regions_not_found', `layer "${p.layer}" of dataset "${p.id}" has no change regions (its plan had no filters.changeregions)`);
        if (cachedImmutable(req, res, `"${layer.version}-${layer.name}-regions"`, t.scoped(p.id, IMMUTABLE, req))) return;
        const readProduct = (cb: (err: Error | null, buf?: Buffer) => void): void => {
          if (!store.storage) return fs.readFile(product.file, cb);
          const key = `${StoreKeys.layer(layer.datasetDir, layer.name, layer.version)}${path.basename(product.file)}`;
          store.storage.get(key).then((buf) => process.nextTick(cb, null, buf), (err) => process.nextTick(cb, err));
        };
        readProduct((err, buf) => {
          if (err) {
            const now = store.getLayer(p.id, p.layer);
            if (isGone(err) && now?.version !== layer.version) {
              return next(new HttpError(404, now ? 'stale_version' : 'layer_not_found', `layer "${p.layer}" of dataset "${p.id}" was replaced; reload the dataset metadata`, now ? { current: now.version } : {}));
            }
            return next(err);
          }
          res.statusCode = 200;
          res.setHeader('Content-Type', product.mediaType);
          res.setHeader('Content-Length', buf!.length);
          res.end(buf);
        });
      },
    }),
  ];
}

/** One positioned read of a byte range of a file (opened and closed per call). */
function readRange(file: string, offset: number, size: number, cb: (err: Error | null, buf?: Buffer) => void): void {
  fs.open(file, 'r', (err, fd) => {
    if (err) return cb(err);
    const buf = Buffer.allocUnsafe(size);
    fs.read(fd, buf, 0, size, offset, (err2, n) => {
      fs.close(fd, () => {});
      if (err2 || n !== size) return cb(err2 ?? new Error(`${path.basename(file)} is truncated`));
      cb(null, buf);
    });
  });
}
