/**
 * Server-rendered panoramas (@vantage/panorama) for the thin clients: `GET /api/panoramas` validates a view
 * (params.ts), checks the rights of every dataset drawn, renders it when no cached file has it, and answers
 * 303 See Other to the content-addressed `GET /api/panoramas/v/<key>.<ext>` (immutable: ETag, a year of
 * caching; private when a dataset drawn is not public). One render gives all three layers: the colour image
 * (`.jpg` / `.webp` / `.png`), the depth (`.depth.gz`) and the point ids (`.id.gz`) of the same key, so a
 * client changes the extension to get another layer of the same picture. `/pick` answers the point under a
 * pixel through the id buffer; `/viewpoints` places the viewpoints of the thin clients.
 *
 * Renders run in the context's render slots (1 at once, 8 waiting, then 503 busy); a client that hangs up
 * leaves the queue, and a render nobody waits for any more is dropped.
 */
import fs from 'node:fs';
import type { Response } from 'express';
import { z } from 'zod';
import { HttpError, route, type AnyRoute } from '@vantage/access/http';
import { idLookup } from '@vantage/panorama';
import { MEDIA_TYPES, gunzipAsync } from '@vantage/panorama/encode';
import { PANORAMA_EXTS, PANORAMA_KEY_RE, PANORAMA_LIMITS, PanoramaQuery, PickQuery, ViewpointsQuery, grownBox, panoramaExt } from '@vantage/panorama/params';
import { eyeOfRow, projectPoint } from '@vantage/panorama/projection';
import { crsShortName } from '@vantage/store';
import type { TileContext } from '../context.ts';
import { cachedImmutable, chooseCoding } from '../http.ts';
import { PanoramaService, clientGone } from '../panorama-service.ts';
import { described } from '../schemas.ts';

/** `:key.:ext`: express gives "abc.depth" + "gz" for a two-dot extension, so the pair is read as one name. */
const ContentParams = z.object({ key: z.string(), ext: z.string() }).transform((p, ctx) => {
  const name = `${p.key}.${p.ext}`;
  const dot = name.indexOf('.');
  const key = name.slice(0, dot), ext = name.slice(dot + 1);
  if (!PANORAMA_KEY_RE.test(key)) ctx.addIssue({ code: 'custom', path: ['key'], message: 'a panorama key is 32 hex digits' });
  if (!(ext in PANORAMA_EXTS)) ctx.addIssue({ code: 'custom', path: ['ext'], message: `the extension is one of ${Object.keys(PANORAMA_EXTS).join(', ')}` });
  return { key, ext };
});

const STATS_HEADER = 'X-Vantage-Panorama';

/**
 * Runs `work` with a signal that aborts when the client hangs up: resolves undefined then (nothing is left to
 * answer), and sends a 503 with Retry-After; everything else as thrown.
 */
async function forClient<T>(res: Response, work: (signal: AbortSignal) => Promise<T>): Promise<T | undefined> {
  const gone = clientGone(res);
  try {
    const out = await work(gone.signal);
    return gone.signal.aborted ? undefined : out;
  } catch (e) {
    if (gone.signal.aborted) return undefined;
    if (e instanceof HttpError && e.code === 'busy') res.setHeader('Retry-After', '5');
    throw e;
  } finally {
    gone.done();
  }
}

export function panoramaRoutes(t: TileContext): AnyRoute[] {
  const svc = new PanoramaService(t);
  const responses400 = described('invalid parameter, named in the message (sizes over the limits, a position outside every dataset drawn, an unknown style, ramp or attribute, a bad projection size, too many datasets, a budget over the limit)');
  return [
    route({
      method: 'get', path: '/api/panoramas',
      summary: 'A panorama (equirect, cube map or ODS stereo: both eyes, left on top) rendered on the server from the LOD index: 303 See Other to its content-addressed URL (rendered first when not cached)',
      tags: ['panoramas'], auth: 'public', query: PanoramaQuery,
      responses: {
        303: described('Location: /api/panoramas/v/<key>.<ext> (ext jpg | webp | png | depth.gz | id.gz); X-Vantage-Panorama: the render\'s stats (JSON)'),
        400: responses400,
        404: described('dataset_not_found: a dataset drawn does not exist or is not visible to the caller'),
        503: described('busy: as many renders running and waiting as the server takes (Retry-After)'),
      },
      async handler({ req, res, query: q }) {
        const r = await svc.resolve(req, q);
        const ext = panoramaExt(q.layer, q.format);
        const done = await forClient(res, (signal) => svc.ensure(r, ext, signal));
        if (!done) return;
        res.statusCode = 303;
        res.setHeader('Location', `/api/panoramas/v/${r.key}.${ext}`);
        res.setHeader('Cache-Control', r.revalidate);
        res.setHeader(STATS_HEADER, JSON.stringify({ key: r.key, cached: done.cached, ...(done.stats as object) }));
        res.setHeader('Content-Length', 0);
        res.end();
      },
    }),
    route({
      method: 'get', path: '/api/panoramas/v/:key.:ext',
      summary: 'A rendered panorama by content key: the colour image (.jpg, .webp, .png) or a g-buffer (.depth.gz float32 metres from the eye, .id.gz uint32 point ids; little-endian, 0 = no point, gzip); immutable; the rights of every dataset drawn are checked again',
      tags: ['panoramas'], auth: 'public', params: ContentParams,
      responses: {
        200: described('the image, or the g-buffer (application/octet-stream, Content-Encoding: gzip unless the client does not take gzip; X-Vantage-Width, X-Vantage-Height)'),
        304: described('not modified'), 400: described('not a panorama key or extension'),
        404: described('not_found: no such panorama in the cache (ask /api/panoramas again); dataset_not_found: a dataset drawn is not visible to the caller; stale_version: a dataset drawn has a newer version'),
        503: described('busy: a layer not encoded yet needs a render and the server is at its limit (Retry-After)'),
      },
      async handler({ req, res, params: { key, ext } }) {
        const { side, r } = await svc.recorded(req, key);
        if (r.key !== key) throw new HttpError(404, 'stale_version', `panorama ${key} was made by another server revision; ask GET /api/panoramas again`);
        const etag = `"${key}.${ext}"`;
        if (cachedImmutable(req, res, etag, r.immutable)) return;
        const read = await forClient(res, async (signal) => {
          const { stats } = await svc.ensure(r, ext, signal);
          const file = svc.cache.path(key, ext);
          const dropped = () => new HttpError(404, 'not_found', `panorama ${key} was just dropped from the cache; ask GET /api/panoramas again`);
          if (!file) throw dropped();
          return { stats, body: await fs.promises.readFile(file).catch((e: NodeJS.ErrnoException) => { throw e.code === 'ENOENT' ? dropped() : e; }) };
        });
        if (!read) return;
        let body: Buffer = read.body;
        res.setHeader(STATS_HEADER, JSON.stringify({ key, ...(read.stats as object) }));
        const what = PANORAMA_EXTS[ext];
        res.statusCode = 200;
        res.setHeader('X-Vantage-Width', String(side.width));
        res.setHeader('X-Vantage-Height', String(side.height));
        if (what.layer === 'color') {
          res.setHeader('Content-Type', MEDIA_TYPES[what.format!]);
        } else {
          res.setHeader('Content-Type', 'application/octet-stream');
          // The file is gzip; a client that does not take it gets the raw little-endian values.
          if (chooseCoding(req.headers['accept-encoding']) === 'identity') body = await gunzipAsync(body);
          else res.setHeader('Content-Encoding', 'gzip');
        }
        res.setHeader('Content-Length', body.length);
        res.end(body);
      },
    }),
    route({
      method: 'get', path: '/api/panoramas/pick',
      summary: 'The point under a pixel of a panorama (the same view parameters, u = column, v = row of the whole image): dataset, node, index, real position, distance from the eye and every attribute; through the id buffer of the cached render (rendered when there is none)',
      tags: ['panoramas'], auth: 'public', query: PickQuery,
      responses: {
        200: described('{ point: null } or { point: { dataset, node, index, position: [x,y,z], distance, attributes } }'),
        400: responses400, 404: described('dataset_not_found: a dataset drawn does not exist or is not visible to the caller'),
        503: described('busy (Retry-After)'),
      },
      async handler({ req, res, query: q }) {
        const r = await svc.resolve(req, q);
        return forClient(res, async (signal) => {
          const { id, batches } = await svc.ids(r, signal);
          const hit = idLookup(batches, id[q.v * q.width + q.u]);
          if (!hit) return { point: null };
          const ds = r.datasets.find((d) => d.meta.id === hit.dataset);
          if (!ds) return { point: null };
          await t.local(r.entries.find((e) => e.meta.id === hit.dataset)!); // cluster mode: the point is read on this host
          const pt = await t.panoramas.point(ds, hit.node, hit.index);
          const view = svc.view(r.p);
          const eye = eyeOfRow(view, q.v + 0.5);
          const proj = projectPoint(view, pt.position).find((x) => x.eye === eye);
          const distance = proj ? proj.depth : Math.hypot(...pt.position.map((v, i) => v - q.position[i]));
          return { point: { dataset: hit.dataset, node: hit.node, index: hit.index, position: pt.position, distance, attributes: pt.attributes } };
        });
      },
    }),
    route({
      method: 'get', path: '/api/panoramas/viewpoints',
      summary: 'Viewpoints for the thin clients over the datasets\' footprint (a grid where there are points, each at ground + eye height), or the one viewpoint at x,y',
      tags: ['panoramas'], auth: 'public', query: ViewpointsQuery,
      responses: {
        200: described('{ crs, bounds: [minx, miny, maxx, maxy], viewpoints: [{ position: [x,y,z], ground }] }'),
        400: described('invalid parameter (datasets, at outside every dataset, spacing giving too many viewpoints)'),
        404: described('dataset_not_found: a dataset does not exist or is not visible to the caller'),
      },
      async handler({ req, query: q }) {
        const entries: Awaited<ReturnType<TileContext['dataset']>>[] = [];
        for (const id of q.datasets) entries.push(await t.dataset(id, req));
        for (const e of entries) await t.local(e); // cluster mode: the viewpoints read the nodes on this host
        const bounds = [Infinity, Infinity, -Infinity, -Infinity];
        for (const e of entries) {
          bounds[0] = Math.min(bounds[0], e.meta.min[0]); bounds[1] = Math.min(bounds[1], e.meta.min[1]);
          bounds[2] = Math.max(bounds[2], e.meta.max[0]); bounds[3] = Math.max(bounds[3], e.meta.max[1]);
        }
        if (q.at) {
          const [x, y] = q.at;
          const inside = entries.some((e) => { const b = grownBox(e.meta.min, e.meta.max); return x >= b.min[0] && x <= b.max[0] && y >= b.min[1] && y <= b.max[1]; });
          if (!inside) throw new HttpError(400, 'bad_request', `invalid query: at: ${x},${y} is outside every dataset named (bounds ${bounds.join(',')}, grown by max(10 m, 10 %))`);
        }
        if (q.spacing !== undefined) {
          const n = Math.ceil(Math.max(1e-9, bounds[2] - bounds[0]) / q.spacing) * Math.ceil(Math.max(1e-9, bounds[3] - bounds[1]) / q.spacing);
          if (n > PANORAMA_LIMITS.maxViewpoints) throw new HttpError(400, 'bad_request', `invalid query: spacing: ${q.spacing} m gives ${n} viewpoints over these datasets, more than ${PANORAMA_LIMITS.maxViewpoints}; take a larger spacing`);
        }
        const datasets = entries.map((e) => ({ meta: e.meta, layers: e.layers() }));
        const viewpoints = await t.panoramas.viewpoints(datasets, { spacing: q.spacing, at: q.at });
        return { crs: crsShortName(entries[0].meta.crs), bounds, viewpoints };
      },
    }),
  ];
}
