/**
 * The tile API over a store (see docs/api.md for the contract the web viewer codes against):
 *
 *   GET /api/datasets
 *   GET /api/datasets/:id
 *   GET /api/datasets/:id/hierarchy?root=r&depth=4
 *   GET /api/datasets/:id/v/:version/nodes/:key
 *   GET /api/datasets/:id/v/:layerVersion/layers/:layer/nodes/:key
 *   GET /api/datasets/:id/v/:layerVersion/layers/:layer/regions
 *   GET /api/datasets/:id/export?format=las|laz[&bbox=minx,miny,minz,maxx,maxy,maxz][&polygon=x1,y1,…][&classes=2,6][&range=attr:min:max][&share=vl_…]
 *   GET /api/query?frame=wgs84|local&bbox=minx,miny,maxx,maxy[&maxLevel=n][&minGeometricError=e]
 *   GET /api/panoramas?datasets=a,b&position=x,y,z&…  (303 to GET /api/panoramas/v/:key.:ext), /pick, /viewpoints
 *
 * One route table (`@vantage/access`'s form: handlers, zod validation, OpenAPI entries), a module per resource
 * (routes/), run by this router; the server's OpenAPI document lists `router.routes`. Every error is JSON
 * `{ error: { code, message } }` (400/404), never a stack trace. Ids and keys are only ever used as catalog
 * lookups, so no request can name a file: the files read are `datasets/<meta.dir>/nodes.bin` of a catalog row
 * and the `layer.bin` of a layer row (`datasets/<datasetDir>/layers/<name>@<version>/`, names checked by the store).
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import type { IncomingMessage, ServerResponse } from 'node:http';
import { ApiRoutes, HttpError, sendHttpError, type AnyRoute, type RouteDef } from '@vantage/access/http';
import type { Store } from '@vantage/store';
import { TileContext, type TileAccess, type TileContextOptions } from './context.ts';
import { datasetRoutes } from './routes/datasets.ts';
import { exportRoutes } from './routes/export.ts';
import { layerRoutes } from './routes/layers.ts';
import { fastNodeHandler, nodeRoutes } from './routes/nodes.ts';
import { queryRoutes } from './routes/query.ts';
import { tiles3dRoutes } from './routes/tiles3d.ts';
import { rasterRoutes } from './routes/rasters.ts';
import { panoramaRoutes } from './routes/panoramas.ts';
import { invalidInput } from './schemas.ts';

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
  access?: TileAccess;
  /** Exports running at once (each reads its dataset twice), default 2; and waiting for a slot, default 8 (more: 503). */
  exports?: { concurrent?: number; queued?: number };
  /** Server-rendered panoramas: node cache, workers, disk cache bound, render slots (TileContextOptions.panoramas). */
  panoramas?: TileContextOptions['panoramas'];
}

export type TileRouter = Router & {
  close(): void;
  /**
   * Answers GET/HEAD of a node payload URL straight from node:http, without express (about 40 % of the
   * request cost on the hot path). Returns false for any other request, which then goes to the router.
   */
  fastNode(req: IncomingMessage, res: ServerResponse): boolean;
  /** The route table (for the server's OpenAPI document). */
  routes: readonly RouteDef[];
};

/** Every route of the tile API, in the order they are matched and documented. */
export function tileRoutes(t: TileContext): AnyRoute[] {
  return [...datasetRoutes(t), ...nodeRoutes(t), ...layerRoutes(t), ...exportRoutes(t), ...tiles3dRoutes(t), ...rasterRoutes(t), ...queryRoutes(t), ...panoramaRoutes(t)];
}

export function createTileRouter(store: Store, opts: TileRouterOptions = {}): TileRouter {
  const t = new TileContext(store, opts);
  const table = new ApiRoutes({ invalid: invalidInput }).add(...tileRoutes(t));
  const router = table.router(undefined, express.Router());
  // Anything else under /api: a JSON 404 (other methods on known paths too: the API is read-only).
  router.use('/api', (req, res) => {
    sendHttpError(res, new HttpError(404, 'not_found', `no API endpoint ${req.method} ${req.baseUrl}${req.path}`.slice(0, 300)));
  });
  router.use(apiErrorHandler);
  return Object.assign(router, { close: () => t.close(), fastNode: fastNodeHandler(t), routes: table.routes });
}

/** Turns any error into the JSON error shape; unexpected ones are logged here and answered with a bare 500. */
export function apiErrorHandler(err: unknown, _req: Request, res: Response, _next: NextFunction): void {
  if (err instanceof HttpError) return sendHttpError(res, err);
  const status = (err as { status?: number; statusCode?: number })?.status ?? (err as { statusCode?: number })?.statusCode;
  if (err instanceof URIError || status === 400) {
    return sendHttpError(res, new HttpError(400, 'bad_request', 'malformed URL (bad percent-encoding)'));
  }
  if (status === 404) return sendHttpError(res, new HttpError(404, 'not_found', 'not found'));
  console.error('vantage tiles: internal error:', err);
  sendHttpError(res, new HttpError(500, 'internal', 'internal server error'));
}
