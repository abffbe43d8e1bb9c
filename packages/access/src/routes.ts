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
}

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
  router(getPrincipal: (req: Request) => Principal = () => ANONYMOUS, into: Router = express.Router()): Router {
    const r = into;
    const invalid = this.opts.invalid ?? invalidInput;
    for (const d of this.routes) {
      r[d.method](d.path, async (req: Request, res: Response, next: NextFunction) => {
        try {
          const principal = getPrincipal(req);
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
          let status = 200;
          const out = await d.handler({ req, res, principal, params, query, body, status: (c: number) => { status = c; }, next } as never);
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
