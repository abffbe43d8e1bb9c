/**
 * Access control for the whole server: who is asking (session cookie, API token, share link), CSRF and
 * origin checks, dataset visibility for the tile / process / job endpoints, and the collaborative API
 * under /api (users, tokens, dataset rights, workspaces, elements, share links, change streams, OpenAPI).
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { isUtf8 } from 'node:buffer';
import type { IncomingMessage } from 'node:http';
import { SESSION_COOKIE, cookie } from './cookies.ts';
import { openAccessDb, type AccessDb } from './db.ts';
import { DatasetRights } from './datasets.ts';
import { HttpError, sendHttpError } from './errors.ts';
import { ChangeHub } from './hub.ts';
import { Presence } from './presence.ts';
import { ChangeStreams } from './streams.ts';
import { ANONYMOUS, type Principal } from './principal.ts';
import { atLeast, datasetLevel, type Level } from './rights.ts';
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
  /** The access database file (e.g. <store>/access.sqlite). */
  file: string;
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
  /** Mark the session cookie Secure (behind HTTPS). Default: when the request came over TLS. */
  secureCookies?: boolean;
  /** Limits of the GeoJSON / KML files uploaded to workspaces (default 20 MiB a file, 200 MiB a workspace). */
  contextFileLimits?: Partial<ContextFileLimits>;
}

const CACHE = Symbol('vantage.principal');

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
  /** Who is in which workspace now (heartbeats in memory; events through the hub). */
  readonly presence: Presence;
  /** Failed logins: 5 per user name, 50 per client address in 15 minutes. */
  readonly logins: LoginLimiter;
  readonly api: ApiRoutes;

  constructor(readonly opts: AccessOptions) {
    this.db = openAccessDb(opts.file);
    this.users = new Users(this.db);
    this.datasets = new DatasetRights(this.db);
    this.workspaces = new Workspaces(this.db);
    this.contextFiles = new ContextFiles(this.db, this.workspaces, { ...DEFAULT_CONTEXT_LIMITS, ...opts.contextFileLimits });
    this.hub = new ChangeHub(this.workspaces);
    this.presence = new Presence(this.hub, opts.presenceTtlMs ?? 15_000);
    this.streams = new ChangeStreams({ hub: this.hub, workspaces: this.workspaces, users: this.users, resolve: (req) => this.resolve(req) });
    this.logins = new LoginLimiter(this.db, 5, 50, 15 * 60_000);
    this.api = buildRoutes(this);
  }

  /** Who is asking; cached on the request. A bad credential counts as none (the routes then answer 401/404). */
  principal(req: IncomingMessage): Principal {
    const cached = (req as unknown as Record<symbol, Principal>)[CACHE];
    if (cached) return cached;
    const p = this.resolve(req);
    (req as unknown as Record<symbol, Principal>)[CACHE] = p;
    return p;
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
  resolve(req: IncomingMessage): Principal {
    const c = this.credentials(req);
    let p: Principal = ANONYMOUS;
    if (c.token !== undefined) {
      const user = this.users.tokenUser(c.token);
      if (user) p = { user, link: null, via: 'token' };
    } else if (c.session) {
      const s = this.users.session(c.session);
      if (s) p = { user: s.user, link: null, via: 'session', csrf: s.csrf };
    }
    if (c.link) {
      const l = this.workspaces.resolveLink(c.link);
      if (l) p = { ...p, link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
    }
    return p;
  }

  datasetLevel(req: IncomingMessage, datasetId: string): Level {
    return datasetLevel(this.db, this.principal(req), datasetId);
  }

  canView(req: IncomingMessage, datasetId: string): boolean {
    return atLeast(this.datasetLevel(req, datasetId), 'view');
  }

  /**
   * Whether the request may view a dataset with a share link token it presents outside the header (the
   * `share` query parameter of a download URL: a link in a page cannot send headers). The token is resolved
   * exactly as the header's would be: a revoked or expired link gives nothing.
   */
  canViewWithLink(req: IncomingMessage, datasetId: string, token: string): boolean {
    const l = this.workspaces.resolveLink(token);
    if (!l) return false;
    const p: Principal = { ...this.principal(req), link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
    return atLeast(datasetLevel(this.db, p, datasetId), 'view');
  }

  /**
   * Runs before every route: refuses state-changing requests from another origin, and those of a cookie
   * session without its CSRF token (header X-CSRF-Token). Bearer tokens and share links are not sent by
   * browsers on their own, so they need no CSRF token.
   */
  guard(): (req: Request, res: Response, next: NextFunction) => void {
    return (req, res, next) => {
      try {
        if (UNSAFE.has(req.method)) {
          const origin = req.headers.origin;
          if (typeof origin === 'string' && origin !== 'null') {
            let host: string | undefined;
            try { host = new URL(origin).host; } catch { host = undefined; }
            if (host !== req.headers.host) throw new HttpError(403, 'csrf', `cross-origin request from ${origin} refused`);
          }
          if (req.headers['sec-fetch-site'] === 'cross-site') throw new HttpError(403, 'csrf', 'cross-site request refused');
          const p = this.principal(req);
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

  close(): void {
    this.presence.close();
    this.streams.closeAll();
    this.hub.close();
    this.db.close();
  }
}
