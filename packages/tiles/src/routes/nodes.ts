/**
 * Node payloads, the bulk of the traffic: stored brotli bytes sent as they are (others re-encoded and cached),
 * immutable per dataset version. Served by the route table and, ahead of express, by `fastNodeHandler`.
 */
import type { IncomingMessage, ServerResponse } from 'node:http';
import { HttpError, route, sendHttpError, type AnyRoute } from '@vantage/access/http';
import { IMMUTABLE, type TileContext } from '../context.ts';
import { nodeContentType } from '../documents.ts';
import { cachedImmutable, chooseCoding, setSecurityHeaders } from '../http.ts';
import { NodeParams, parse, described } from '../schemas.ts';
import type { z } from 'zod';

const NODE_PATH_RE = /^\/api\/datasets\/([^/?#]+)\/v\/([^/?#]+)\/nodes\/([^/?#]+)$/;

/**
 * One node payload, framework-free so that the server can answer it before express's routing (the hot path).
 * One awaited rights check (`t.dataset`); the rest runs as before.
 */
async function serveNode(t: TileContext, req: IncomingMessage, res: ServerResponse, p: z.output<typeof NodeParams>, next: (err?: unknown) => void): Promise<void> {
  const e = await t.dataset(p.id, req);
  if (p.version !== e.version) {
    throw new HttpError(404, 'stale_version', `version ${p.version} of dataset "${p.id}" is not the current one; reload its metadata`, { current: e.version });
  }
  const node = e.node(p.key);
  if (!node) throw new HttpError(404, 'node_not_found', `dataset "${p.id}" has no node ${p.key}`);
  if (cachedImmutable(req, res, `"${e.version}-${p.key}"`, t.scoped(p.id, IMMUTABLE, req))) return;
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
  const hit = t.transcoded.get(cacheKey);
  if (hit) return send(hit, coding === 'gzip' ? 'gzip' : undefined);
  e.read(node, (err, stored, done) => {
    if (err) return next(err);
    t.transcode(stored!, coding, cacheKey, send, next, done);
  });
}

export function nodeRoutes(t: TileContext): AnyRoute[] {
  return [
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/nodes/:key', summary: 'A node payload (the dataset\'s codec, e.g. vpc2; Content-Encoding br / gzip / identity); immutable', tags: ['tiles'], auth: 'public',
      params: NodeParams,
      responses: {
        200: described('the payload'), 204: described('a node whose points all went to its parent'), 304: described('not modified'), 400: described('invalid parameter'),
        404: described('no such dataset or node, or not visible to the caller; stale_version: not the current version (error.current)'),
      },
      handler: ({ req, res, params, next }) => serveNode(t, req, res, params, next),
    }),
  ];
}

/**
 * Answers GET/HEAD of a node payload URL straight from node:http, without express (about 40 % of the request
 * cost on the hot path). Returns false for any other request, which then goes to the router.
 */
export function fastNodeHandler(t: TileContext): (req: IncomingMessage, res: ServerResponse) => boolean {
  return (req, res) => {
    if (req.method !== 'GET' && req.method !== 'HEAD') return false;
    const url = req.url ?? '';
    const q = url.indexOf('?');
    const m = NODE_PATH_RE.exec(q < 0 ? url : url.slice(0, q));
    if (!m) return false;
    // The fast path skips express and its middleware: the headers every response carries are set here.
    setSecurityHeaders(res);
    const fail = (err: unknown): void => {
      if (err instanceof HttpError) return sendHttpError(res, err);
      console.error('vantage tiles: internal error:', err);
      sendHttpError(res, new HttpError(500, 'internal', 'internal error'));
    };
    try {
      let params;
      try {
        params = { id: decodeURIComponent(m[1]), version: decodeURIComponent(m[2]), key: decodeURIComponent(m[3]) };
      } catch {
        throw new HttpError(400, 'bad_request', 'invalid path: bad percent-encoding');
      }
      serveNode(t, req, res, parse(NodeParams, params, 'path'), (err) => { if (err) fail(err); }).catch(fail);
    } catch (e) {
      fail(e);
    }
    return true;
  };
}
