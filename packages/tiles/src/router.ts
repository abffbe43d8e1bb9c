/**
 * The tile API over a store (see docs/api.md for the contract the web viewer codes against):
 *
 *   GET /api/datasets
 *   GET /api/datasets/:id
 *   GET /api/datasets/:id/hierarchy?root=r&depth=4
 *   GET /api/datasets/:id/v/:version/nodes/:key
 *   GET /api/datasets/:id/v/:layerVersion/layers/:layer/nodes/:key
 *   GET /api/query?frame=wgs84|local&bbox=minx,miny,maxx,maxy[&maxLevel=n][&minGeometricError=e]
 *
 * Every input is validated with zod; every error is JSON `{ error: { code, message } }` (400/404), never a
 * stack trace. Ids and keys are checked against strict patterns and only ever used as catalog lookups, so no
 * request can name a file: the files read are `datasets/<meta.dir>/nodes.bin` of a catalog row and the
 * `layer.bin` of a layer row (`datasets/<datasetDir>/layers/<name>@<version>/`, names checked by the store).
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import type { IncomingMessage, ServerResponse } from 'node:http';
import path from 'node:path';
import zlib from 'node:zlib';
import { z } from 'zod';
import { DATASET_ID_RE, LAYER_NAME_RE, VERSION_RE, type DatasetMeta, type LayerMeta, type NodeRecord, type Rect, type Store } from '@vantage/store';
import { CatalogCache, type VersionEntry } from './catalog-cache.ts';
import { lonLatBoxToDataset } from './geo.ts';
import { ApiError, ByteLru, chooseCoding, etagMatches, sendError, sendJson, setSecurityHeaders } from './http.ts';

export const NODE_KEY_RE = /^r[0-7]{0,30}$/;
/** Content type of node payloads of a dataset whose codec is e.g. 'vpc2+br' (the payload format, then the compression). */
export const nodeContentType = (codec: string): string => `application/vnd.vantage.${codec.split('+')[0]}`;
export const LAYER_CONTENT_TYPE = 'application/vnd.vantage.vpl1';

const IMMUTABLE = 'public, max-age=31536000, immutable';
const HIERARCHY_CACHE = 'public, max-age=60';
const REVALIDATE = 'no-cache';

const Id = z.string().regex(DATASET_ID_RE, 'a dataset id is lowercase letters, digits and "-", at most 64 characters');
const Key = z.string().regex(NODE_KEY_RE, 'a node key is "r" followed by at most 30 octant digits 0-7');
const Version = z.string().regex(VERSION_RE, 'a version is lowercase letters, digits and "-"');
const intIn = (lo: number, hi: number) =>
  z.string().regex(/^\d{1,3}$/, 'must be an integer').transform(Number).pipe(z.number().int().min(lo).max(hi));
const finite = z.string().trim().min(1, 'must be a number').transform(Number).pipe(z.number());

const DatasetParams = z.object({ id: Id });
const NodeParams = z.object({ id: Id, version: Version, key: Key });
const LayerName = z.string().regex(LAYER_NAME_RE, 'a layer name is a lowercase letter followed by up to 63 lowercase letters, digits, "_" or "-"');
const LayerNodeParams = z.object({ id: Id, version: Version, layer: LayerName, key: Key });
const HierarchyQuery = z.object({ root: Key.default('r'), depth: intIn(1, 8).default(4) });
const Bbox = z.string().transform((s, ctx): Rect => {
  const parts = s.split(',');
  const v = parts.map((p) => (p.trim() === '' ? NaN : Number(p)));
  if (parts.length !== 4 || v.some((x) => !Number.isFinite(x))) {
    ctx.addIssue({ code: 'custom', message: 'bbox must be 4 finite numbers: minx,miny,maxx,maxy' });
    return z.NEVER;
  }
  if (v[0] > v[2] || v[1] > v[3]) {
    ctx.addIssue({ code: 'custom', message: 'bbox min must not exceed max (minx,miny,maxx,maxy)' });
    return z.NEVER;
  }
  return v as Rect;
});
const QueryParams = z.object({
  frame: z.enum(['wgs84', 'local']),
  bbox: Bbox,
  maxLevel: intIn(0, 30).optional(),
  minGeometricError: finite.pipe(z.number().min(0)).optional(),
}).refine((q) => q.frame !== 'wgs84' || (q.bbox[0] >= -180 && q.bbox[2] <= 180 && q.bbox[1] >= -90 && q.bbox[3] <= 90), {
  message: 'a wgs84 bbox is lon,lat,lon,lat within [-180,180] × [-90,90]', path: ['bbox'],
});

function parse<T extends z.ZodType>(schema: T, value: unknown, what: string): z.infer<T> {
  const r = schema.safeParse(value);
  if (r.success) return r.data;
  const msg = r.error.issues.map((i) => `${i.path.length ? i.path.join('.') : what}: ${i.message}`).join('; ');
  throw new ApiError(400, 'bad_request', `invalid ${what}: ${msg}`);
}

/** Node metadata as the API shows it (hierarchy pages and queries). */
export interface ApiNode {
  key: string; numPoints: number; min: number[]; max: number[]; spacing: number; geometricError: number; childMask: number; byteSize: number;
}
const apiNode = (n: NodeRecord): ApiNode => ({
  key: n.key, numPoints: n.numPoints, min: n.min, max: n.max, spacing: n.spacing,
  geometricError: n.geometricError, childMask: n.childMask, byteSize: n.byteSize,
});

export const versionOf = (meta: DatasetMeta): string => meta.dir.slice(meta.dir.indexOf('@') + 1);

export function datasetSummary(d: DatasetMeta) {
  return {
    id: d.id, name: d.name, pointCount: d.pointCount, nodeCount: d.nodeCount, depth: d.depth, bytes: d.bytes,
    min: d.min, max: d.max, crs: d.crs, frame: d.frame, footprint: d.footprint, version: versionOf(d),
  };
}

/** A layer as `GET /api/datasets/:id` lists it. */
export function layerSummary(l: LayerMeta) {
  return {
    name: l.name, version: l.version,
    attributes: l.attributes.map((a) => ({ name: a.name, type: a.type, min: a.min, max: a.max, noData: a.noData, ...(a.description ? { description: a.description } : {}) })),
    pointCount: l.pointCount, nodeCount: l.nodeCount, bytes: l.bytes, selection: l.selection, createdAt: l.createdAt,
    ...(l.runId ? { runId: l.runId } : {}), ...(l.provenance ? { provenance: l.provenance } : {}),
    url: `/api/datasets/${l.datasetId}/v/${l.version}/layers/${l.name}/nodes/{key}`,
  };
}

export function datasetDetail(d: DatasetMeta, layers: LayerMeta[] = []) {
  const version = versionOf(d);
  const side = 2 ** d.cubeBits;
  return {
    id: d.id, name: d.name, version, pointCount: d.pointCount, nodeCount: d.nodeCount, depth: d.depth,
    min: d.min, max: d.max, scale: d.scale, offset: d.offset,
    cube: { min: [0, 1, 2].map((a) => d.cubeMin[a] * d.scale[a] + d.offset[a]), size: [0, 1, 2].map((a) => side * d.scale[a]) },
    gridSize: d.gridSize,
    dimensions: d.dimensions.map((m) => ({
      name: m.name, type: m.type, min: m.min ?? null, max: m.max ?? null,
      ...(m.description ? { description: m.description } : {}), ...(m.extra ? { extra: true } : {}),
      ...(m.scale !== undefined ? { scale: m.scale } : {}), ...(m.offset !== undefined ? { offset: m.offset } : {}),
      ...(m.noData !== undefined ? { noData: m.noData } : {}),
    })),
    crs: d.crs, frame: d.frame, footprint: d.footprint, codec: d.codec,
    layers: layers.map(layerSummary),
    urls: {
      hierarchy: `/api/datasets/${d.id}/hierarchy`,
      node: `/api/datasets/${d.id}/v/${version}/nodes/{key}`,
    },
  };
}

/** The tile API for the server's OpenAPI document: the same zod schemas the routes validate with. */
export const TILE_API_DOC = [
  { method: 'get', path: '/api/datasets', summary: 'Datasets the caller may view', tags: ['tiles'] },
  { method: 'get', path: '/api/datasets/:id', summary: 'A dataset: bounds, CRS, attributes with ranges, layers, URL templates', tags: ['tiles'], params: DatasetParams },
  { method: 'get', path: '/api/datasets/:id/hierarchy', summary: 'A page of the node hierarchy (bounds, counts, spacing, geometric error)', tags: ['tiles'], params: DatasetParams, query: HierarchyQuery },
  { method: 'get', path: '/api/datasets/:id/v/:version/nodes/:key', summary: 'A node payload (the dataset\'s codec, e.g. vpc2; Content-Encoding br / gzip / identity); immutable', tags: ['tiles'], params: NodeParams },
  { method: 'get', path: '/api/datasets/:id/v/:version/layers/:layer/nodes/:key', summary: 'A node\'s columns of an attribute layer (vpl1); immutable', tags: ['tiles'], params: LayerNodeParams },
  { method: 'get', path: '/api/query', summary: 'Nodes of every visible dataset meeting a box (WGS 84 or local frame)', tags: ['tiles'], query: QueryParams },
] as const;

export interface TileRouterOptions {
  /** Bytes of gzip/identity re-encodings kept (LRU) for clients without brotli. Default 64 MiB. */
  transcodeCacheBytes?: number;
  /** Bytes of hierarchy pages kept (LRU). Default 16 MiB. */
  hierarchyCacheBytes?: number;
  /** gzip level for clients without brotli. Default 4. */
  gzipLevel?: number;
  /**
   * Dataset rights. A request that may not view a dataset gets the same 404 as for a dataset that does not
   * exist (its metadata, nodes and layers stay hidden); answers about non-public datasets are cacheable by
   * the browser only (Cache-Control: private). Default: every dataset is public.
   */
  access?: { canView(req: IncomingMessage, datasetId: string): boolean; isPublic(datasetId: string): boolean };
}

export type TileRouter = Router & {
  close(): void;
  /**
   * Answers GET/HEAD of a node payload URL straight from node:http, without express (about 40 % of the
   * request cost on the hot path). Returns false for any other request, which then goes to the router.
   */
  fastNode(req: IncomingMessage, res: ServerResponse): boolean;
};

const NODE_PATH_RE = /^\/api\/datasets\/([^/?#]+)\/v\/([^/?#]+)\/nodes\/([^/?#]+)$/;

export function createTileRouter(store: Store, opts: TileRouterOptions = {}): TileRouter {
  const catalog = new CatalogCache(store);
  const transcoded = new ByteLru<Buffer>(opts.transcodeCacheBytes ?? 64 * 2 ** 20);
  const pages = new ByteLru<Buffer>(opts.hierarchyCacheBytes ?? 16 * 2 ** 20);
  const gzipLevel = opts.gzipLevel ?? 4;
  catalog.onRetire = (version) => {
    transcoded.dropPrefix(`${version}/`);
    pages.dropPrefix(`${version}/`);
  };
  const router = express.Router();

  const access = opts.access;
  /** A stored (brotli) payload for a client without brotli: decompressed, gzipped if it takes gzip, cached. */
  const transcode = (stored: Buffer, coding: string, cacheKey: string, send: (b: Buffer, enc?: string) => void, next: (e: unknown) => void, done?: () => void): void => {
    zlib.brotliDecompress(stored, (err2, raw) => {
      done?.();
      if (err2) return next(err2);
      if (coding === 'identity') {
        transcoded.set(cacheKey, raw);
        return send(raw);
      }
      zlib.gzip(raw, { level: gzipLevel }, (err3, gz) => {
        if (err3) return next(err3);
        transcoded.set(cacheKey, gz);
        send(gz, 'gzip');
      });
    });
  };
  const dataset = (id: string, req: IncomingMessage): VersionEntry => {
    const e = catalog.get(id);
    if (!e || (access && !access.canView(req, id))) throw new ApiError(404, 'dataset_not_found', `no dataset "${id}"`);
    return e;
  };
  /** Cache-Control for an answer about one dataset: shared caches only for public ones. */
  const scoped = (id: string, policy: string): string => (!access || access.isPublic(id) ? policy : policy.replace(/^public\b/, 'private').replace(/^no-cache$/, 'private, no-cache'));

  router.get('/api/datasets', (req, res) => {
    if (!access) {
      const body = catalog.list((metas) => Buffer.from(JSON.stringify({ datasets: metas.map(datasetSummary) })));
      return sendJson(res, body, { 'Cache-Control': REVALIDATE });
    }
    // The list depends on who asks.
    const metas = store.listDatasets().filter((d) => access.canView(req, d.id));
    sendJson(res, JSON.stringify({ datasets: metas.map(datasetSummary) }), { 'Cache-Control': 'private, no-cache' });
  });

  router.get('/api/datasets/:id', (req, res) => {
    const { id } = parse(DatasetParams, req.params, 'path');
    const e = dataset(id, req);
    const layers = e.layers();
    // Layers change without a new dataset version: they take part in the ETag.
    const lrev = layers.length ? `-l${createHash('sha1').update(layers.map((l) => `${l.name}@${l.version}`).join(',')).digest('hex').slice(0, 12)}` : '';
    const etag = `"${e.version}-meta${lrev}"`;
    const cc = scoped(id, REVALIDATE);
    if (etagMatches(req.headers['if-none-match'], etag)) return notModified(res, { ETag: etag, 'Cache-Control': cc });
    sendJson(res, JSON.stringify(datasetDetail(e.meta, layers)), { ETag: etag, 'Cache-Control': cc });
  });

  router.get('/api/datasets/:id/hierarchy', (req, res) => {
    const { id } = parse(DatasetParams, req.params, 'path');
    const q = parse(HierarchyQuery, req.query, 'query');
    const e = dataset(id, req);
    const etag = `"${e.version}-h${q.depth}-${q.root}"`;
    const headers = { ETag: etag, 'Cache-Control': scoped(id, HIERARCHY_CACHE) };
    if (etagMatches(req.headers['if-none-match'], etag)) return notModified(res, headers);
    const cacheKey = `${e.version}/h/${q.root}/${q.depth}`;
    let body = pages.get(cacheKey);
    if (!body) {
      const top = q.root.length - 1;
      const last = top + q.depth;
      if (!e.node(q.root)) throw new ApiError(404, 'node_not_found', `dataset "${id}" has no node ${q.root}`);
      const nodes = store.nodes(id, { prefix: q.root, maxLevel: last });
      const more = nodes.filter((n) => n.level === last && n.childMask !== 0).map((n) => n.key);
      body = Buffer.from(JSON.stringify({ root: q.root, depth: q.depth, version: e.version, nodes: nodes.map(apiNode), more }));
      pages.set(cacheKey, body);
    }
    sendJson(res, body, headers);
  });

  /** Node payloads, framework-free so the server can answer them before express's routing (the hot path). */
  const serveNode = (req: IncomingMessage, res: ServerResponse, params: unknown, next: (err?: unknown) => void): void => {
    const p = parse(NodeParams, params, 'path');
    const e = dataset(p.id, req);
    if (p.version !== e.version) {
      throw new ApiError(404, 'stale_version', `version ${p.version} of dataset "${p.id}" is not the current one; reload its metadata`, { current: e.version });
    }
    const node = e.node(p.key);
    if (!node) throw new ApiError(404, 'node_not_found', `dataset "${p.id}" has no node ${p.key}`);
    if (cachedImmutable(req, res, `"${e.version}-${p.key}"`, scoped(p.id, IMMUTABLE))) return;
    if (node.byteSize === 0) {
      // An inner node whose points all went to its parent: nothing to send (documented: 204).
      res.statusCode = 204;
      res.end();
      return;
    }
    const coding = chooseCoding(req.headers['accept-encoding']);
    const send = (buf: Buffer, encoding?: string, done?: () => void): void => {
      res.statusCode = 200;
      res.setHeader('Content-Type', nodeContentType(e.meta.codec));
      if (encoding) res.setHeader('Content-Encoding', encoding);
      res.setHeader('Content-Length', buf.length);
      if (!done) {
        res.end(buf);
        return;
      }
      // The pooled buffer goes back only once the response is fully handed to the kernel ('finish');
      // if the connection dies first, it is simply left to the garbage collector.
      res.end(buf, done);
    };
    if (coding === 'br') {
      e.read(node, (err, buf, done) => (err ? next(err) : send(buf!, 'br', done)));
      return;
    }
    const cacheKey = `${e.version}/${coding}/${p.key}`;
    const hit = transcoded.get(cacheKey);
    if (hit) return send(hit, coding === 'gzip' ? 'gzip' : undefined);
    e.read(node, (err, stored, done) => {
      if (err) return next(err);
      transcode(stored!, coding, cacheKey, send, next, done);
    });
  };

  router.get('/api/datasets/:id/v/:version/nodes/:key', (req, res, next) => serveNode(req, res, req.params, next));

  /** A node's columns of one layer (vpl1, stored brotli-compressed): negotiated and cached like node payloads. */
  router.get('/api/datasets/:id/v/:version/layers/:layer/nodes/:key', (req, res, next) => {
    const p = parse(LayerNodeParams, req.params, 'path');
    const e = dataset(p.id, req);
    const layer = e.layer(p.layer);
    if (!layer) {
      const names = e.layers().map((l) => l.name);
      throw new ApiError(404, 'layer_not_found', `dataset "${p.id}" has no layer "${p.layer}"${names.length ? ` (layers: ${names.join(', ')})` : ''}`);
    }
    if (p.version !== layer.version) {
      throw new ApiError(404, 'stale_version', `version ${p.version} of layer "${p.layer}" of dataset "${p.id}" is not the current one; reload the dataset metadata`, { current: layer.version });
    }
    const node = e.node(p.key);
    if (!node) throw new ApiError(404, 'node_not_found', `dataset "${p.id}" has no node ${p.key}`);
    if (cachedImmutable(req, res, `"${layer.version}-${layer.name}-${p.key}"`, scoped(p.id, IMMUTABLE))) return;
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
    const hit = coding === 'br' ? undefined : transcoded.get(cacheKey);
    if (hit) return send(hit, coding === 'gzip' ? 'gzip' : undefined);
    readRange(path.join(store.layerDir(layer), 'layer.bin'), rec.byteOffset, rec.byteSize, (err, stored) => {
      if (err) {
        // Replaced (and its files removed) since the lookup: the client's version is stale now.
        const now = store.getLayer(p.id, p.layer);
        if ((err as NodeJS.ErrnoException).code === 'ENOENT' && now?.version !== layer.version) {
          return next(new ApiError(404, now ? 'stale_version' : 'layer_not_found', `layer "${p.layer}" of dataset "${p.id}" was replaced; reload the dataset metadata`, now ? { current: now.version } : {}));
        }
        return next(err);
      }
      if (coding === 'br') return send(stored!, 'br');
      transcode(stored!, coding, cacheKey, send, next);
    });
  });

  router.get('/api/query', (req, res) => {
    const q = parse(QueryParams, req.query, 'query');
    const out: { id: string; version: string; nodes: ApiNode[] }[] = [];
    for (const meta of store.queryDatasets(q.frame, q.bbox)) {
      const e = catalog.get(meta.id);
      if (!e || (access && !access.canView(req, meta.id))) continue;
      const box = q.frame === 'local'
        ? { min: [q.bbox[0], q.bbox[1]], max: [q.bbox[2], q.bbox[3]] }
        : lonLatBoxToDataset(e.meta, q.bbox);
      if (!box) continue;
      const nodes = store.queryNodes(meta.id, box, { maxLevel: q.maxLevel, minGeometricError: q.minGeometricError });
      if (nodes.length) out.push({ id: meta.id, version: e.version, nodes: nodes.map(apiNode) });
    }
    sendJson(res, JSON.stringify({ datasets: out }), { 'Cache-Control': access ? 'private, no-cache' : REVALIDATE });
  });

  // Anything else under /api: a JSON 404 (other methods on known paths too: the API is read-only).
  router.use('/api', (req, res) => {
    sendError(res, new ApiError(404, 'not_found', `no API endpoint ${req.method} ${req.baseUrl}${req.path}`.slice(0, 300)));
  });

  router.use(apiErrorHandler);

  const fastNode = (req: IncomingMessage, res: ServerResponse): boolean => {
    if (req.method !== 'GET' && req.method !== 'HEAD') return false;
    const url = req.url ?? '';
    const q = url.indexOf('?');
    const m = NODE_PATH_RE.exec(q < 0 ? url : url.slice(0, q));
    if (!m) return false;
    // The fast path skips express and its middleware: the headers every response carries are set here.
    setSecurityHeaders(res);
    const fail = (err: unknown): void => {
      if (err instanceof ApiError) return sendError(res as unknown as Response, err);
      console.error('vantage tiles: internal error:', err);
      sendError(res as unknown as Response, new ApiError(500, 'internal', 'internal error'));
    };
    try {
      let params;
      try {
        params = { id: decodeURIComponent(m[1]), version: decodeURIComponent(m[2]), key: decodeURIComponent(m[3]) };
      } catch {
        throw new ApiError(400, 'bad_request', 'invalid path: bad percent-encoding');
      }
      serveNode(req, res, params, (err) => { if (err) fail(err); });
    } catch (e) {
      fail(e);
    }
    return true;
  };

  return Object.assign(router, { close: () => catalog.close(), fastNode });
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

/** Headers of an immutable, encoding-negotiated payload; answers 304 (and returns true) when the client has it. */
function cachedImmutable(req: IncomingMessage, res: ServerResponse, etag: string, cacheControl: string): boolean {
  res.setHeader('ETag', etag);
  res.setHeader('Cache-Control', cacheControl);
  res.setHeader('Vary', 'Accept-Encoding');
  if (!etagMatches(req.headers['if-none-match'], etag)) return false;
  res.statusCode = 304;
  res.end();
  return true;
}

function notModified(res: Response, headers: Record<string, string>): void {
  for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
  res.statusCode = 304;
  res.end();
}

/** Turns any error into the JSON error shape; unexpected ones are logged here and answered with a bare 500. */
export function apiErrorHandler(err: unknown, _req: Request, res: Response, _next: NextFunction): void {
  if (err instanceof ApiError) return sendError(res, err);
  const status = (err as { status?: number; statusCode?: number })?.status ?? (err as { statusCode?: number })?.statusCode;
  if (err instanceof URIError || status === 400) {
    return sendError(res, new ApiError(400, 'bad_request', 'malformed URL (bad percent-encoding)'));
  }
  if (status === 404) return sendError(res, new ApiError(404, 'not_found', 'not found'));
  console.error('vantage tiles: internal error:', err);
  sendError(res, new ApiError(500, 'internal', 'internal server error'));
}
