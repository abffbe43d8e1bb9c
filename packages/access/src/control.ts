/**
 * Access control for the whole server: who is asking (session cookie, API token, share link), CSRF and
 * origin checks, dataset visibility for the tile / process / job endpoints, and the collaborative API
 * under /api (users, tokens, dataset rights, workspaces, elements, share links, change streams, OpenAPI).
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { isUtf8 } from 'node:buffer';
import type { IncomingMessage } from 'node:http';
import { SESSION_COOKIE, cookie } from './cookies.ts';
import type { SqlDb } from '@vantage/sql';
import { deferredDb, openAccessDb, type AccessDb } from './db.ts';
import { DatasetRights } from './datasets.ts';
import { HttpError, sendHttpError } from './errors.ts';
import { ChangeHub, type PubSub } from './hub.ts';
import { Presence } from './presence.ts';
import { ChangeStreams } from './streams.ts';
import { ANONYMOUS, type Principal } from './principal.ts';
import { atLeast, datasetView, type DatasetView, type Level } from './rights.ts';
import type { ApiRoutes, RouteDef } from './routes.ts';
import { buildRoutes, type MeasureFn } from './api.ts';
import { ContextFiles, DEFAULT_CONTEXT_LIMITS, type ContextFileLimits } from './context/files.ts';
import { LoginLimiter, Users } from './users.ts';
import { Workspaces } from './workspaces.ts';

export { SESSION_COOKIE };
export const SHARE_HEADER = 'x-vantage-share';
export const CSRF_HEADER = 'x-csrf-token';
const UNSAFE = new Set(['POST', 'PUT', 'PATCH', 'DELETE']);

export interface AccessOptions {
  /**
   * The access database: a sqlite file (e.g. <store>/access.sqlite) or a postgres:// URL (schema `access`);
   * or `sql`, one already open (migrated here).
   */
  file?: string;
  db?: string;
  sql?: SqlDb;
  /**
   * Pub-sub between server processes (cluster mode: `openPubSub(redisUrl)` of @vantage/queue): change streams
   * wake at once on another process's write, presence is shared. Without it: this process only (the change
   * feed still reaches every process on the database, by polling). Closed with the AccessControl.
   */
  pubsub?: PubSub | Promise<PubSub>;
  /** Datasets that exist (for listing rights of unknown ids as 404). */
  datasetExists: (id: string) => boolean;
  /** Computes measurement results that need point data (volume, profile). */
  measure?: MeasureFn;
  /** Largest JSON body of the /api routes, bytes. Default 256 KiB. */
  bodyLimit?: number;
  /**
   * Routes of other routers to list in /api/openapi.json (e.g. the tile API's table), asked for when the
   * document is: the other router may be made after this.
   */
  documentedRoutes?: () => readonly RouteDef[];
  /** A dataset's CRS (the workspace GeoJSON export names it); null when unknown. */
  datasetCrs?: (id: string) => { epsg?: number; wkt?: string } | null;
  /** How long a presence entry lives without a heartbeat, ms. Default 15 000. */
  presenceTtlMs?: number;
  /**
   * How often the change hub reads the feed while anyone listens, as a safety net beside the wake-ups (this
   * process's writes, pub-sub messages). Default 100 ms without pub-sub, 1 s with it.
   */
  changesPollMs?: number;
  /** Mark the session cookie Secure (behind HTTPS). Default: when the request came over TLS. */
  secureCookies?: boolean;
  /** Limits of the GeoJSON / KML files uploaded to workspaces (default 20 MiB a file, 200 MiB a workspace). */
  contextFileLimits?: Partial<ContextFileLimits>;
}

const CACHE = Symbol('vantage.principal');
const NOBODY: Promise<Principal> = Promise.resolve(ANONYMOUS);
/** The principal once resolved (what `known` answers synchronously). */
const RESOLVED = Symbol('vantage.principal.resolved');

const CHARSET_RE = /;\s*charset\s*=\s*"?([^";\s]*)"?/i;
const NOT_UTF8 = 'vantage.json.not_utf8', BAD_UTF8 = 'vantage.json.bad_utf8';
/**
 * JSON under /api is UTF-8 only (RFC 8259 §8.1), whatever the body parser could decode: a UTF-16/32 byte order
 * mark, or a NUL byte among the first four (UTF-16/32 without a mark: UTF-8 JSON never holds a raw NUL), is
 * another encoding; other invalid bytes are a broken body rather than characters to replace silently.
 */
function checkUtf8(_req: unknown, _res: unknown, buf: Buffer): void {
  const b = buf.subarray(0, 4);
  const bom16 = (b[0] === 0xfe && b[1] === 0xff) || (b[0] === 0xff && b[1] === 0xfe);
  const bom32 = b[0] === 0 && b[1] === 0 && b[2] === 0xfe && b[3] === 0xff;
  if (bom16 || bom32) throw Object.assign(new Error('this body has a UTF-16/32 byte order mark'), { type: NOT_UTF8 });
  if (b.includes(0)) throw Object.assign(new Error('this body looks like UTF-16/32: it holds NUL bytes'), { type: NOT_UTF8 });
  if (!isUtf8(buf)) throw Object.assign(new Error('invalid UTF-8'), { type: BAD_UTF8 });
}

export class AccessControl {
  readonly db: AccessDb;
  readonly users: Users;
  readonly datasets: DatasetRights;
  readonly workspaces: Workspaces;
  /** GeoJSON / KML files uploaded to workspaces as context layers. */
  readonly contextFiles: ContextFiles;
  readonly hub: ChangeHub;
  /** The open change streams (SSE); `streams.closeAll()` ends them, telling the clients why. */
  readonly streams: ChangeStreams;
  /** Who is in which workspace now (heartbeats in memory, shared over pub-sub; events through the hub). */
  readonly presence: Presence;
  /** Failed logins: 5 per user name, 50 per client address in 15 minutes. */
  readonly logins: LoginLimiter;
  readonly api: ApiRoutes;
  /**
   * Resolves once the database is open and migrated (and the pub-sub subscribed); rejects with why it could
   * not be. Every service call waits for it, so the object is usable at once; `AccessControl.open` awaits it.
   */
  readonly ready: Promise<void>;
  private bus: PubSub | null = null;

  /** Open the access services: the database migrated, the feed's position taken, pub-sub subscribed. */
  static async open(opts: AccessOptions): Promise<AccessControl> {
    const ac = new AccessControl(opts);
    try {
      await ac.ready;
    } catch (e) {
      await ac.close().catch(() => {});
      throw e;
    }
    return ac;
  }

  /** Prefer `AccessControl.open` (errors at once); this one reports them through `ready` and every call. */
  constructor(readonly opts: AccessOptions) {
    const target = opts.sql?.target ?? opts.db ?? opts.file;
    if (!target) throw new Error('AccessControl: give the database (file, db or sql)');
    const opened = opts.sql ? openAccessDb(opts.sql) : openAccessDb(target);
    this.db = deferredDb(opened, target);
    this.users = new Users(this.db);
    this.datasets = new DatasetRights(this.db);
    this.workspaces = new Workspaces(this.db);
    this.contextFiles = new ContextFiles(this.db, this.workspaces, { ...DEFAULT_CONTEXT_LIMITS, ...opts.contextFileLimits });
    // The bus is known synchronously when given as an object; a promise of one is waited for in `ready`.
    const bus: PubSub | null = opts.pubsub && !(opts.pubsub instanceof Promise) ? opts.pubsub : null;
    let busReady: Promise<PubSub | null> = Promise.resolve(bus);
    let hubBus: PubSub | null = bus;
    if (opts.pubsub instanceof Promise) {
      // A forwarding bus: the hub and presence subscribe through it once the connection is there.
      const p = opts.pubsub;
      busReady = p;
      hubBus = {
        publish: async (c, m) => (await p).publish(c, m),
        subscribe: async (c, fn) => (await p).subscribe(c, fn),
        close: async () => (await p).close(),
      };
    }
    this.hub = new ChangeHub(this.workspaces, hubBus, opts.changesPollMs);
    this.presence = new Presence(this.hub, opts.presenceTtlMs ?? 15_000, Date.now, hubBus);
    this.streams = new ChangeStreams({ hub: this.hub, workspaces: this.workspaces, users: this.users, resolve: (req) => this.resolve(req) });
    this.logins = new LoginLimiter(this.db, 5, 50, 15 * 60_000);
    this.api = buildRoutes(this);
    const hub = this.hub, presence = this.presence;
    this.ready = (async () => {
      await opened;
      this.bus = await busReady;
      await hub.start();
      await presence.start();
    })();
    this.ready.catch(() => { /* reported to whoever awaits `ready` or calls a service */ });
  }

  /** Who is asking; cached on the request (the promise). A bad credential counts as none (the routes then answer 401/404). */
  principal(req: IncomingMessage): Promise<Principal> {
    const bag = req as unknown as Record<symbol, unknown>;
    const cached = bag[CACHE] as Promise<Principal> | undefined;
    if (cached) return cached;
    const h = req.headers;
    if (h.authorization === undefined && h.cookie === undefined && h[SHARE_HEADER] === undefined) {
      // No credentials at all (most tile requests of public datasets): nobody, without a database read.
      bag[RESOLVED] = ANONYMOUS;
      return (bag[CACHE] = NOBODY);
    }
    return (bag[CACHE] = this.resolve(req).then((p) => (bag[RESOLVED] = p))) as Promise<Principal>;
  }

  /**
   * The principal `principal(req)` (or the `identify` middleware) resolved for this request; anonymous when
   * it was not asked for yet, so a caller that forgot to get it first refuses rather than grants. For the
   * synchronous rules of other routers (the processes' job scopes), behind `identify`.
   */
  known(req: IncomingMessage): Principal {
    return ((req as unknown as Record<symbol, Principal | undefined>)[RESOLVED]) ?? ANONYMOUS;
  }

  /** Middleware: resolves the request's principal (for `known`) before the routers behind it. */
  identify(): (req: Request, res: Response, next: NextFunction) => void {
    return (req, _res, next) => { this.principal(req).then(() => next(), next); };
  }

  /** The credentials the request presents, as sent: a bearer token, else the session cookie; a share link. */
  credentials(req: IncomingMessage): { token?: string; session?: string; link?: string } {
    const auth = req.headers.authorization;
    const share = req.headers[SHARE_HEADER];
    const link = typeof share === 'string' && share ? share : undefined;
    if (typeof auth === 'string' && /^Bearer\s+/i.test(auth)) return { token: auth.replace(/^Bearer\s+/i, '').trim(), link };
    return { session: cookie(req, SESSION_COOKIE), link };
  }

  /** Who the request's credentials name now, without the cache (change streams re-check with it). */
  async resolve(req: IncomingMessage): Promise<Principal> {
    const c = this.credentials(req);
    let p: Principal = ANONYMOUS;
    if (c.token !== undefined) {
      const user = await this.users.tokenUser(c.token);
      if (user) p = { user, link: null, via: 'token' };
    } else if (c.session) {
      const s = await this.users.session(c.session);
      if (s) p = { user: s.user, link: null, via: 'session', csrf: s.csrf };
    }
    if (c.link) {
      const l = await this.workspaces.resolveLink(c.link);
      if (l) p = { ...p, link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
    }
    return p;
  }

  async datasetLevel(req: IncomingMessage, datasetId: string): Promise<Level> {
    return (await datasetView(this.db, await this.principal(req), datasetId)).level;
  }

  /**
   * The request's level on a dataset and whether the dataset is public, in one check (the tile routes: the
   * level decides the answer, the flag its Cache-Control). Nothing is cached past the request: a revoke
   * counts from the next request on.
   */
  async datasetView(req: IncomingMessage, datasetId: string): Promise<DatasetView> {
    return datasetView(this.db, await this.principal(req), datasetId);
  }

  async canView(req: IncomingMessage, datasetId: string): Promise<boolean> {
    return atLeast((await datasetView(this.db, await this.principal(req), datasetId)).level, 'view');
  }

  /**
   * Whether the request may view a dataset with a share link token it presents outside the header (the
   * `share` query parameter of a download URL: a link in a page cannot send headers). The token is resolved
   * exactly as the header's would be: a revoked or expired link gives nothing.
   */
  async canViewWithLink(req: IncomingMessage, datasetId: string, token: string): Promise<boolean> {
    const l = await this.workspaces.resolveLink(token);
    if (!l) return false;
    const p: Principal = { ...(await this.principal(req)), link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
    return atLeast((await datasetView(this.db, p, datasetId)).level, 'view');
  }

  /**
   * Runs before every route: refuses state-changing requests from another origin, and those of a cookie
   * session without its CSRF token (header X-CSRF-Token). Bearer tokens and share links are not sent by
   * browsers on their own, so they need no CSRF token.
   */
  guard(): (req: Request, res: Response, next: NextFunction) => void {
    return async (req, res, next) => {
      try {
        if (UNSAFE.has(req.method)) {
          const origin = req.headers.origin;
          if (typeof origin === 'string' && origin !== 'null') {
            let host: string | undefined;
            try { host = new URL(origin).host; } catch { host = undefined; }
            if (host !== req.headers.host) throw new HttpError(403, 'csrf', `cross-origin request from ${origin} refused`);
          }
          if (req.headers['sec-fetch-site'] === 'cross-site') throw new HttpError(403, 'csrf', 'cross-site request refused');
          const p = await this.principal(req);
          if (p.via === 'session' && req.headers[CSRF_HEADER] !== p.csrf) {
            throw new HttpError(403, 'csrf', 'missing or wrong X-CSRF-Token header (GET /api/auth/me gives it)');
          }
        }
        next();
      } catch (e) {
        if (e instanceof HttpError) sendHttpError(res, e);
        else next(e);
      }
    };
  }

  /** The /api routes of this package (JSON bodies up to the limit), with JSON errors. */
  router(): Router {
    const r = express.Router();
    const json = express.json({ limit: this.opts.bodyLimit ?? 256 * 1024, strict: true, verify: checkUtf8 });
    const principal = (req: Request) => this.principal(req);
    // Routes whose body is a file (an uploaded GeoJSON may well be application/json) come before the JSON parser.
    r.use(this.api.router(principal, express.Router(), (d) => d.raw !== undefined));
    r.use('/api', (req, res, next) => {
      if (!UNSAFE.has(req.method)) return next();
      const charset = CHARSET_RE.exec(String(req.headers['content-type'] ?? ''))?.[1].toLowerCase();
      if (charset !== undefined && charset !== 'utf-8' && charset !== 'utf8') {
        return sendHttpError(res, new HttpError(415, 'unsupported_media_type', `send the JSON body as UTF-8, not ${charset.slice(0, 40)}`));
      }
      json(req, res, (err?: unknown) => {
        if (!err) return next();
        const e = err as { type?: string; status?: number; message?: string };
        if (e.type === NOT_UTF8) return sendHttpError(res, new HttpError(415, 'unsupported_media_type', `send the JSON body as UTF-8 (${e.message})`));
        if (e.type === BAD_UTF8) return sendHttpError(res, new HttpError(400, 'bad_request', 'the body is not valid UTF-8'));
        if (e.type === 'entity.too.large') return sendHttpError(res, new HttpError(413, 'payload_too_large', `the body is larger than ${this.opts.bodyLimit ?? 256 * 1024} bytes`));
        if (e.type === 'entity.parse.failed') return sendHttpError(res, new HttpError(400, 'bad_request', 'the body is not valid JSON'));
        if (e.type === 'encoding.unsupported' || e.type === 'charset.unsupported') return sendHttpError(res, new HttpError(415, 'unsupported_media_type', 'send UTF-8 JSON'));
        return sendHttpError(res, new HttpError(e.status && e.status < 500 ? e.status : 400, 'bad_request', 'the body could not be read'));
      });
    });
    r.use(this.api.router(principal, express.Router(), (d) => d.raw === undefined));
    r.use('/api', (err: unknown, _req: Request, res: Response, next: NextFunction) => {
      if (err instanceof HttpError) return sendHttpError(res, err);
      next(err);
    });
    return r;
  }

  setSessionCookie(req: Request, res: Response, token: string | null, maxAgeS = 7 * 24 * 3600): void {
    const secure = this.opts.secureCookies ?? (req.secure || req.headers['x-forwarded-proto'] === 'https');
    const v = token === null ? '' : encodeURIComponent(token);
    res.setHeader('Set-Cookie', `${SESSION_COOKIE}=${v}; Path=/; HttpOnly; SameSite=Strict; Max-Age=${token === null ? 0 : maxAgeS}${secure ? '; Secure' : ''}`);
  }

  /** Ends the streams, stops listening, closes the pub-sub connection it was given and the database. */
  async close(): Promise<void> {
    this.presence.close();
    this.streams.closeAll();
    await this.hub.close();
    const bus = this.bus ?? (this.opts.pubsub ? await Promise.resolve(this.opts.pubsub).catch(() => null) : null);
    await bus?.close().catch(() => {});
    await this.db.close().catch(() => {});
  }
}
