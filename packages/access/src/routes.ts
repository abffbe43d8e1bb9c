/**
 * Route definitions that are at once the express handlers, the input validation (zod: params, query,
 * body) and the OpenAPI 3.1 document: one table, so the docs, the validators and the authorization matrix
 * test (which walks `routes`) cannot drift apart. The tile API (`@vantage/tiles`) declares its routes in
 * this form too: its own table, run by its own router, documented in the same OpenAPI document.
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { z } from 'zod';
import { HttpError } from './errors.ts';
import { ANONYMOUS, type Principal } from './principal.ts';

export type Method = 'get' | 'post' | 'put' | 'patch' | 'delete';

export interface RouteContext<P, Q, B> {
  req: Request;
  res: Response;
  principal: Principal;
  params: P;
  query: Q;
  body: B;
  /** Set the status of the JSON answer (default 200). */
  status(code: number): void;
  /** For a handler that answers itself and fails later (in a callback): hands the error on, as a throw would. */
  next(err?: unknown): void;
  /**
   * Reads the request body as sent, for a route with `raw` (415 / 413 as the route says); a handler checks
   * the caller's rights first, so a refused upload is not read.
   */
  raw(): Promise<Buffer>;
}

/** A route whose body is a file rather than JSON: the media types it takes and its largest size. */
export interface RawBody { types: string[]; limit: number; description: string }

export interface RouteDef<P extends z.ZodType = z.ZodType, Q extends z.ZodType = z.ZodType, B extends z.ZodType = z.ZodType> {
  method: Method;
  /** Express path, e.g. "/api/workspaces/:id". */
  path: string;
  summary: string;
  tags?: string[];
  /** Who may call it at all (finer checks happen in the handler): anyone, a logged-in user, an admin. */
  auth: 'public' | 'user' | 'admin';
  params?: P;
  query?: Q;
  body?: B;
  /** The body is read as bytes (one of these media types, at most `limit` bytes) instead of JSON. */
  raw?: RawBody;
  responses: Record<number, { description: string; schema?: z.ZodType }>;
  /** Returns the JSON body (undefined: the handler answered itself, e.g. SSE). */
  handler(ctx: RouteContext<z.output<P>, z.output<Q>, z.output<B>>): unknown | Promise<unknown>;
}

/** A route of any schemas: what route modules return and tables hold. */
// eslint-disable-next-line @typescript-eslint/no-explicit-any
export type AnyRoute = RouteDef<any, any, any>;

/** Identity helper keeping the schema types of a route. */
export function route<P extends z.ZodType, Q extends z.ZodType, B extends z.ZodType>(def: RouteDef<P, Q, B>): RouteDef<P, Q, B> {
  return def;
}

/** Where an input failed validation: the path parameters, the query string or the JSON body. */
export type InputPart = 'path' | 'query' | 'body';

/** The collaborative API's 400: up to 10 issues, each named by its part and field (`body.name: …`). */
function invalidInput(e: z.ZodError, where: InputPart): HttpError {
  return new HttpError(400, 'bad_request', e.issues.slice(0, 10).map((i) => `${where}${i.path.length ? `.${i.path.join('.')}` : ''}: ${i.message}`).join('; '));
}

/**
 * The body of a `raw` route: 415 unless it is one of the route's media types, 413 past its limit (at once
 * when Content-Length says so, else when the bytes pass it; node drains the rest after the answer).
 */
function readRaw(req: Request, spec: RawBody): Promise<Buffer> {
  const type = String(req.headers['content-type'] ?? '').split(';')[0].trim().toLowerCase();
  if (!spec.types.includes(type)) {
    return Promise.reject(new HttpError(415, 'unsupported_media_type', `send the file as ${spec.types.join(', ')}${type ? `, not ${type.slice(0, 80)}` : ' (no Content-Type was given)'}`));
  }
  const tooLarge = () => new HttpError(413, 'payload_too_large', `the file is larger than ${spec.limit} bytes (${Math.round(spec.limit / 1048576)} MiB), the most this accepts`);
  const declared = Number(req.headers['content-length']);
  if (Number.isFinite(declared) && declared > spec.limit) return Promise.reject(tooLarge());
  return new Promise((resolve, reject) => {
    const chunks: Buffer[] = [];
    let n = 0, done = false;
    const finish = (e: Error | null) => {
      if (done) return;
      done = true;
      req.off('data', onData);
      if (e) { req.resume(); reject(e); } else resolve(Buffer.concat(chunks, n));
    };
    const onData = (c: Buffer) => {
      n += c.length;
      if (n > spec.limit) finish(tooLarge());
      else chunks.push(c);
    };
    req.on('data', onData);
    req.once('end', () => finish(null));
    req.once('error', () => finish(new HttpError(400, 'bad_request', 'the upload was cut off')));
  });
}

export interface ApiRoutesOptions {
  /** The error of an input that fails its schema (default: the collaborative API's wording). */
  invalid?: (e: z.ZodError, where: InputPart) => HttpError;
}

export class ApiRoutes {
  readonly routes: RouteDef[] = [];

  constructor(private readonly opts: ApiRoutesOptions = {}) {}

  add(...defs: AnyRoute[]): this {
    for (const d of defs) this.routes.push(d as unknown as RouteDef);
    return this;
  }

  /**
   * Express router running every route: auth gate, zod validation, handler, JSON answer; errors go to the
   * next error handler. Without `getPrincipal` every request is anonymous (a router of public routes);
   * with `into`, the routes are added to that router.
   */
  router(getPrincipal: (req: Request) => Principal | Promise<Principal> = () => ANONYMOUS, into: Router = express.Router(), only: (d: RouteDef) => boolean = () => true): Router {
    const r = into;
    const invalid = this.opts.invalid ?? invalidInput;
    for (const d of this.routes.filter(only)) {
      r[d.method](d.path, async (req: Request, res: Response, next: NextFunction) => {
        try {
          const principal = await getPrincipal(req);
          if (d.auth !== 'public' && !principal.user) throw new HttpError(401, 'unauthorized', 'log in first (session cookie or Authorization: Bearer <token>)');
          if (d.auth === 'admin' && principal.user?.role !== 'admin') throw new HttpError(403, 'forbidden', 'only an administrator may do this');
          const parse = <S extends z.ZodType | undefined>(s: S, v: unknown, where: InputPart) => {
            if (!s) return v;
            const p = s.safeParse(v);
            if (!p.success) throw invalid(p.error, where);
            return p.data;
          };
          const params = parse(d.params, req.params, 'path');
          const query = parse(d.query, req.query, 'query');
          if (d.body && !['get', 'delete'].includes(d.method) && !req.is('application/json')) {
            throw new HttpError(415, 'unsupported_media_type', 'send the body as application/json');
          }
          const body = parse(d.body, req.body ?? {}, 'body');
          const raw = () => (d.raw ? readRaw(req, d.raw) : Promise.resolve(Buffer.alloc(0)));
          let status = 200;
          const out = await d.handler({ req, res, principal, params, query, body, raw, status: (c: number) => { status = c; }, next } as never);
          if (out === undefined || res.headersSent) return;
          res.status(status).setHeader('Cache-Control', 'no-store');
          res.json(out);
        } catch (e) {
          next(e);
        }
      });
    }
    return r;
  }

  /** The OpenAPI 3.1 document of every route, plus routes of other tables, served by other routers (`extra`). */
  openapi(info: { title: string; version: string; description?: string }, extra: readonly RouteDef[] = []): Record<string, unknown> {
    const paths: Record<string, Record<string, unknown>> = {};
    const js = (s: z.ZodType, io: 'input' | 'output') => {
      const j = z.toJSONSchema(s, { io, unrepresentable: 'any', target: 'draft-2020-12' }) as Record<string, unknown>;
      delete j.$schema;
      return j;
    };
    for (const d of [...this.routes, ...extra]) {
      const p = d.path.replace(/:([A-Za-z_]+)/g, '{$1}');
      const parameters: unknown[] = [];
      for (const [where, s] of [['path', d.params], ['query', d.query]] as const) {
        if (!s) continue;
        const schema = js(s, 'input') as { properties?: Record<string, unknown>; required?: string[] };
        for (const [name, ps] of Object.entries(schema.properties ?? {})) {
          parameters.push({ name, in: where, required: where === 'path' || (schema.required ?? []).includes(name), schema: ps });
        }
      }
      const op: Record<string, unknown> = {
        summary: d.summary,
        tags: d.tags,
        operationId: `${d.method}${p.replace(/[{}]/g, '').split('/').map((s) => s.charAt(0).toUpperCase() + s.slice(1)).join('').replace(/[^A-Za-z0-9]/g, '')}`,
        security: d.auth === 'public' ? [{}, { session: [] }, { token: [] }] : [{ session: [] }, { token: [] }],
        ...(parameters.length ? { parameters } : {}),
        ...(d.body ? { requestBody: { required: true, content: { 'application/json': { schema: js(d.body, 'input') } } } } : {}),
        ...(d.raw ? { requestBody: { required: true, description: d.raw.description, content: Object.fromEntries(d.raw.types.map((t) => [t, { schema: { type: 'string', format: 'binary', maxLength: d.raw!.limit } }])) } } : {}),
        responses: Object.fromEntries(Object.entries(d.responses).map(([code, r]) => [code, {
          description: r.description,
          ...(r.schema ? { content: { 'application/json': { schema: js(r.schema, 'output') } } } : {}),
        }])),
      };
      (paths[p] ??= {})[d.method] = op;
    }
    return {
      openapi: '3.1.0',
      info,
      paths,
      components: {
        securitySchemes: {
          session: { type: 'apiKey', in: 'cookie', name: 'vantage_session', description: 'from POST /api/auth/login; state-changing requests also need the X-CSRF-Token header' },
          token: { type: 'http', scheme: 'bearer', description: 'API token (POST /api/tokens or `vantage token create`)' },
        },
        schemas: { Error: { type: 'object', properties: { error: { type: 'object', properties: { code: { type: 'string' }, message: { type: 'string' } }, required: ['code', 'message'] } } } },
      },
    };
  }
}
