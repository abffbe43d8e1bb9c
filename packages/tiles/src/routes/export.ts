/**
 * A dataset, or a box / polygon / class subset of it, as a LAS 1.4 or LAZ download (@vantage/export): every
 * attribute and every layer (as extra bytes), the dataset's CRS, scale and offset.
 *
 * The header comes first and holds the counts and bounds, so the points are read twice: a counting pass,
 * then the streamed one (each pass holds one node's columns; LAZ one chunk more). LAS answers carry a
 * Content-Length; LAZ ones are chunked. Writes wait for the socket to drain; a client that hangs up stops
 * the export at the next node or write, and its files are closed. An error after the first byte cuts the
 * connection, so a download is never a file that looks complete but is not.
 */
import { HttpError, route, type AnyRoute } from '@vantage/access/http';
import { DatasetExport, FilterError, exportFileName, exportMediaType, parseBbox, parseClasses, parsePolygon, parseRanges, type ExportFilter } from '@vantage/export';
import type { Response } from 'express';
import { z } from 'zod';
import type { TileContext } from '../context.ts';
import { DatasetParams, described } from '../schemas.ts';

/** A query string field read by one of @vantage/export's parsers (the one home of these text forms). */
const parsed = <T>(parse: (s: string) => T) => z.string().transform((s, ctx): T => {
  try {
    return parse(s);
  } catch (e) {
    if (!(e instanceof FilterError)) throw e;
    ctx.addIssue({ code: 'custom', message: e.problem });
    return z.NEVER;
  }
});

export const ExportQuery = z.object({
  format: z.enum(['las', 'laz'], { error: 'format must be "las" or "laz"' }),
  bbox: parsed(parseBbox).optional().describe('minx,miny,minz,maxx,maxy,maxz in the dataset\'s CRS, bounds included'),
  polygon: parsed(parsePolygon).optional().describe('x1,y1,x2,y2,… (at least 3 vertices): an XY polygon extruded over all heights'),
  classes: parsed(parseClasses).optional().describe('class values, e.g. 2,6'),
  range: parsed(parseRanges).optional().describe('attribute:min:max[;attribute:min:max…], bounds included; layer attributes as <layer>.<attribute>; points without a value never match'),
  share: z.string().max(200).optional().describe('a share link token, for download links that cannot send the X-Vantage-Share header'),
});

/** Writes `b`, then resolves once the socket takes more (`drain`); rejects when the export is aborted. */
function writeWithBackpressure(res: Response, signal: AbortSignal, b: Uint8Array): Promise<void> {
  return new Promise((resolve, reject) => {
    if (signal.aborted) return reject(signal.reason);
    if (res.write(b)) return resolve();
    const done = (err?: unknown) => {
      res.off('drain', onDrain);
      signal.removeEventListener('abort', onAbort);
      if (err) reject(err); else resolve();
    };
    const onDrain = () => done();
    const onAbort = () => done(signal.reason);
    res.on('drain', onDrain);
    signal.addEventListener('abort', onAbort, { once: true });
  });
}

export function exportRoutes(t: TileContext): AnyRoute[] {
  return [
    route({
      method: 'get', path: '/api/datasets/:id/export',
      summary: 'The dataset, or a box / polygon / class subset, as a LAS 1.4 or LAZ download with every attribute and layer (layers as extra bytes named <layer>.<attribute>); streamed',
      tags: ['tiles'], auth: 'public',
      params: DatasetParams, query: ExportQuery,
      responses: {
        200: described('the file (Content-Disposition: attachment; X-Vantage-Points: the number of points)'),
        400: described('invalid parameter (format, bbox, polygon, classes, range; an attribute the dataset does not have)'),
        404: described('no such dataset, or not visible to the caller'),
        503: described('busy: as many exports running and waiting as the server takes (Retry-After)'),
      },
      async handler({ req, res, params: { id }, query: q }) {
        const e = await (q.share ? t.datasetWithLink(id, req, q.share) : t.dataset(id, req));
        const filter: ExportFilter = { bbox: q.bbox, polygon: q.polygon, classes: q.classes, ranges: q.range };
        const ac = new AbortController();
        const onClose = () => { if (!res.writableFinished) ac.abort(new Error('the client closed the connection')); };
        res.on('close', onClose);
        let ex: DatasetExport | undefined;
        let release: (() => void) | null = null;
        try {
          // Each export reads its dataset twice: a few at a time, the others wait their turn (or get a 503).
          release = await t.exportSlots.take(ac.signal);
          if (!release) {
            const b = t.exportSlots.busy;
            res.setHeader('Retry-After', '30');
            throw new HttpError(503, 'busy', `${b.running} exports are running and ${b.waiting} waiting on this server; try again in a minute`);
          }
          await t.local(e);
          ex = await DatasetExport.open(t.store, id, { format: q.format, filter, meta: e.meta, layers: e.layers(), signal: ac.signal, lazPool: t.lazPool });
          const start = (o: { points: number; bytes: number | undefined }) => {
            res.statusCode = 200;
            res.setHeader('Content-Type', exportMediaType(q.format));
            res.setHeader('Content-Disposition', `attachment; filename="${exportFileName(id, q.format)}"`);
            res.setHeader('Cache-Control', 'private, no-store');
            res.setHeader('X-Vantage-Points', String(o.points));
            if (o.bytes !== undefined) res.setHeader('Content-Length', String(o.bytes));
          };
          if (req.method === 'HEAD') {
            const st = await ex.count();
            start({ points: st.count, bytes: undefined });
            res.end();
            return;
          }
          await ex.stream((b) => writeWithBackpressure(res, ac.signal, b), start);
          res.end();
        } catch (err) {
          if (ac.signal.aborted) return; // the client is gone: nobody to answer
          if (!res.headersSent) throw err instanceof FilterError ? new HttpError(400, 'bad_request', `invalid query: ${err.message}`) : err;
          console.error(`vantage tiles: export of dataset "${id}" failed after the first byte:`, err);
          res.destroy(err as Error);
        } finally {
          res.off('close', onClose);
          await ex?.close();
          release?.();
        }
      },
    }),
  ];
}
