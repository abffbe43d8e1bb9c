/** Datasets: the list the caller may view, one dataset's metadata, its thumbnail, pages of its node hierarchy. */
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import { HttpError, route, type AnyRoute } from '@vantage/access/http';
import { HIERARCHY_CACHE, REVALIDATE, type TileContext } from '../context.ts';
import { apiNode, datasetDetail, datasetSummary } from '../documents.ts';
import { etagMatches, notModified, sendJson } from '../http.ts';
import { z } from 'zod';
import { DatasetParams, HierarchyQuery, described } from '../schemas.ts';
import type { ServerResponse } from 'node:http';
import { BlobNotFoundError } from '@vantage/storage';
import { StoreKeys } from '@vantage/store';

const ThumbnailQuery = z.object({
  v: z.string().max(128).optional().describe('the dataset version the list gave (a new version is a new URL); not checked'),
  share: z.string().max(200).optional().describe('a share link token, for <img> elements that cannot send the X-Vantage-Share header'),
});


export function datasetRoutes(t: TileContext): AnyRoute[] {
  const { store, catalog, access, pages } = t;
  return [
    route({
      method: 'get', path: '/api/datasets', summary: 'Datasets the caller may view', tags: ['tiles'], auth: 'public',
      responses: { 200: described('`{ datasets }`: id, name, counts, bounds, CRS (with its short name), frame, footprint, version, owner, public flag, area, thumbnail URL and creation time of each') },
      async handler({ req, res }) {
        if (!access) {
          const body = catalog.list((metas) => Buffer.from(JSON.stringify({ datasets: metas.map((d) => datasetSummary(d)) })));
          return sendJson(res, body, { 'Cache-Control': REVALIDATE });
        }
        // The list depends on who asks.
        const out = [];
        for (const d of store.listDatasets()) {
          const v = await access.view(req, d.id);
          if (v.canView) out.push(datasetSummary(d, (await access.owner?.(d.id)) ?? null, v.public));
        }
        sendJson(res, JSON.stringify({ datasets: out }), { 'Cache-Control': 'private, no-cache' });
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id', summary: 'A dataset: bounds, CRS, attributes with ranges, layers, URL templates', tags: ['tiles'], auth: 'public',
      params: DatasetParams,
      responses: { 200: described('the dataset (ETag: its version and layers)'), 304: described('not modified'), 400: described('invalid id'), 404: described('no such dataset, or not visible to the caller') },
      async handler({ req, res, params: { id } }) {
        const e = await t.dataset(id, req);
        const layers = e.layers();
        // Layers change without a new dataset version: they take part in the ETag.
        const lrev = layers.length ? `-l${createHash('sha1').update(layers.map((l) => `${l.name}@${l.version}`).join(',')).digest('hex').slice(0, 12)}` : '';
        const etag = `"${e.version}-meta${lrev}"`;
        const cc = t.scoped(id, REVALIDATE, req);
        if (etagMatches(req.headers['if-none-match'], etag)) return notModified(res, { ETag: etag, 'Cache-Control': cc });
        sendJson(res, JSON.stringify(datasetDetail(e.meta, layers)), { ETag: etag, 'Cache-Control': cc });
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/thumbnail', summary: 'A top-down thumbnail of the dataset (image/webp, rendered from its LOD index at ingest)', tags: ['tiles'], auth: 'public',
      params: DatasetParams, query: ThumbnailQuery,
      responses: {
        200: described('the WebP image (ETag: the dataset version)'), 304: described('not modified'),
        404: described('no such dataset, not visible to the caller, or ingested before thumbnails existed (ingest it again)'),
      },
      async handler({ req, res, params: { id }, query: q }) {
        const e = await (q.share ? t.datasetWithLink(id, req, q.share) : t.dataset(id, req));
        const th = e.meta.thumbnail;
        if (!th) throw new HttpError(404, 'not_found', `dataset "${id}" has no thumbnail: it was ingested before thumbnails were rendered at ingest; ingest it again to get one`);
        // The thumbnail is part of the dataset version (its folder): the version is its ETag.
        const etag = `"${e.version}-thumb"`;
        const headers = { ETag: etag, 'Cache-Control': t.scoped(id, REVALIDATE, req) };
        if (etagMatches(req.headers['if-none-match'], etag)) return notModified(res, headers);
        const gone = () => new HttpError(404, 'not_found', `the thumbnail of dataset "${id}" is gone (re-ingested meanwhile?); reload the dataset list`);
        let body: Buffer;
        if (store.storage) {
          // Object storage (cluster mode): this version's object (its own key), through the store's cache.
          return store.storage.get(StoreKeys.thumbnail(e.meta.dir)).then(
            (buf) => sendThumbnail(res, headers, buf),
            (err) => { throw err instanceof BlobNotFoundError ? gone() : err; },
          );
        }
        try {
          body = fs.readFileSync(store.layout.thumbnailFile(e.meta.dir));
        } catch {
          throw gone();
        }
        sendThumbnail(res, headers, body);
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/hierarchy', summary: 'A page of the node hierarchy (bounds, counts, spacing, geometric error)', tags: ['tiles'], auth: 'public',
      params: DatasetParams, query: HierarchyQuery,
      responses: {
        200: described('`{ root, depth, version, nodes, more }`: the nodes down to depth levels below root; `more`: keys whose children need the next page'),
        304: described('not modified'), 400: described('invalid parameter'), 404: described('no such dataset or node, or not visible to the caller'),
      },
      async handler({ req, res, params: { id }, query: q }) {
        const e = await t.dataset(id, req);
        const etag = `"${e.version}-h${q.depth}-${q.root}"`;
        const headers = { ETag: etag, 'Cache-Control': t.scoped(id, HIERARCHY_CACHE, req) };
        if (etagMatches(req.headers['if-none-match'], etag)) return notModified(res, headers);
        const cacheKey = `${e.version}/h/${q.root}/${q.depth}`;
        let body = pages.get(cacheKey);
        if (!body) {
          const top = q.root.length - 1;
          const last = top + q.depth;
          if (!e.node(q.root)) throw new HttpError(404, 'node_not_found', `dataset "${id}" has no node ${q.root}`);
          const nodes = store.nodes(id, { prefix: q.root, maxLevel: last });
          const more = nodes.filter((n) => n.level === last && n.childMask !== 0).map((n) => n.key);
          body = Buffer.from(JSON.stringify({ root: q.root, depth: q.depth, version: e.version, nodes: nodes.map(apiNode), more }));
          pages.set(cacheKey, body);
        }
        sendJson(res, body, headers);
      },
    }),
  ];
}

function sendThumbnail(res: ServerResponse, headers: Record<string, string>, body: Buffer): void {
  res.statusCode = 200;
  res.setHeader('Content-Type', 'image/webp');
  for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
  res.setHeader('Content-Length', body.length);
  res.end(body);
}
