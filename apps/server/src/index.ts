/**
 * The Vantage HTTP server: the tile API (`@vantage/tiles`), OGC API - Processes (`@vantage/processes`: saved
 * pipeline plans as processes, run as jobs kept in <storeDir>/jobs.sqlite) and the web viewer's static files.
 * No response compression middleware: node payloads are stored brotli-compressed and sent as they are.
 */
import express, { type NextFunction, type Request, type Response } from 'express';
import fs from 'node:fs';
import type { AddressInfo } from 'node:net';
import http from 'node:http';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { AccessControl, HttpError, atLeast, openAccessDb, sendHttpError, type PubSub } from '@vantage/access';
import { openPubSub } from '@vantage/queue';
import type { SqlDb } from '@vantage/sql';
import { MeasureError, measure } from '@vantage/measure';
import { Engine, JobManager, builtinRegistry, materializePlan, openJobsDb, type NodeRegistry, type RemoteKernels } from '@vantage/pipeline';
import { OgcException, ProcessCatalog, createProcessesRouter, type ProcessesRouter } from '@vantage/processes';
import { Store } from '@vantage/store';
import { CSP, apiErrorHandler, createTileRouter, setSecurityHeaders } from '@vantage/tiles';
import { UploadsDb, createUploads, type UploadsService } from '@vantage/uploads';

const here = path.dirname(fileURLToPath(import.meta.url));
export const DEFAULT_WEB_ROOT = path.resolve(here, '../../web/dist');
/** The repository's saved plans (processes). */
export const DEFAULT_PIPELINE_DIR = path.resolve(here, '../../../pipelines');

export interface ServerOptions {
  storeDir: string;
  /** Folder of the built web viewer; default apps/web/dist of this repository. */
  webRoot?: string;
  /**
   * Folders of saved plans served as processes (`<id>.json`; on an id in several, the first folder wins).
   * Default: the repository's pipelines/ folder, then <storeDir>/pipelines (read at every request).
   */
  pipelineDirs?: string[];
  /**
   * Folders that administrators' file inputs ("*.path", e.g. read.path, write.path) of processes executed
   * over HTTP may lie in. Default: <storeDir>/files. Every user's relative paths resolve in their own folder
   * <storeDir>/files/<username>, and other users' may name files only there. Inside the store folder only
   * files/ is open (its datasets, catalog and databases never are), and the plan folders never are.
   */
  dataRoots?: string[];
  /** Jobs a user (not an administrator) may run or queue at once (more: 429). Default 2. */
  maxJobsPerUser?: number;
  /**
   * Bytes a user's folder files/<username> may hold before their executions are refused (413). Default 10 GiB.
   * Uploads (/api/uploads) count the folder and the user's unfinished uploads together against the same quota.
   */
  quotaBytes?: number;
  /** Largest single upload (tus Upload-Length) in bytes. Default 100 GiB. */
  maxUploadBytes?: number;
  /** Worker threads of each upload's ingest (one ingest at a time; default: the ingest's own). */
  ingestWorkers?: number;
  /** Node types of the pipeline engine (default: every built-in node). */
  registry?: NodeRegistry;
  /** Kernel worker threads of the pipeline engine (default: available CPUs). */
  pipelineThreads?: number;
  /** Executions reading more points than this (LAS headers) answer asynchronously. Default 2 000 000. */
  syncLimitPoints?: number;
  /** Synchronous executions still running after this long answer asynchronously (201). Default 30 s. */
  syncTimeoutMs?: number;
  /** An opened store (openServer's, in cluster mode); the server closes it. Default: `Store.open(storeDir)`. */
  store?: Store;
  /** The jobs database (openServer's `openJobsDb(db)` in cluster mode); the server closes it. Default: `<storeDir>/jobs.sqlite`. */
  jobsDb?: SqlDb;
  /** The uploads database (openServer's `UploadsDb.open(db)` in cluster mode); the server closes it. Default: `<storeDir>/uploads.sqlite`. */
  uploadsDb?: UploadsDb;
  /** Bring the store's catalog up to date with a shared one this often (cluster mode: CATALOG_REFRESH_MS). */
  catalogRefreshMs?: number;
  /**
   * The access database instead of <storeDir>/access.sqlite: a postgres:// URL (schema `access`) or an open
   * SqlDb (openServer's, from --db; the server closes it).
   */
  accessDb?: string | SqlDb;
  /** Pub-sub between replicas for change streams and presence (openServer's, from --redis; the server closes it). */
  pubsub?: PubSub | Promise<PubSub>;
  /**
   * The pipeline engine's kernel tasks on the cluster's workers (openServer's `clusterKernelsFor`, from --redis
   * and --storage); the server closes it after the engine. Default: every kernel on this process's threads.
   */
  remote?: RemoteKernels & { close(): Promise<void> };
  /** The settings an upload's ingest thread publishes with (openServer's --storage / --db; see @vantage/uploads). */
  uploadsCluster?: { storage?: string; db?: string; redis?: string };
  /**
   * Cluster mode: the uploads' heartbeat, how often a stopped server's uploads are looked for and taken over (0: at
   * start only) and when another host's count as stopped (see @vantage/uploads UploadsOptions; defaults there).
   */
  uploadsTiming?: { heartbeatMs?: number; takeOverEveryMs?: number; staleAfterMs?: number };
}

/** Cluster mode (README "Cluster mode"): the shared services instead of the store folder's files. */
export interface ClusterServerOptions {
  /** Payloads: `s3://bucket[/prefix]?endpoint=…` or a folder (@vantage/storage). */
  storage?: string;
  /** Catalog, users, jobs and uploads: `postgres://…`. */
  db?: string;
  /** Change streams and presence across replicas: `redis://…`. */
  redis?: string;
}

/**
 * How often a replica brings its catalog up to date with the shared one (a publication or deletion made through
 * another replica or by an ingest elsewhere): one `SELECT version` when nothing changed (@vantage/store replica.ts), so
 * a second costs nothing, and a client sees another host's new dataset within about a second.
 */
export const CATALOG_REFRESH_MS = 1000;

/**
 * The server in any configuration. Without storage/db/redis it is `createServer` (the embedded default,
 * unchanged); with them it opens the shared parts first (they are asynchronous) and hands them to createServer.
 * Every piece of state a request needs lives in those shared services, so any number of these servers may run
 * behind a load balancer, and any of them may die at any time.
 */
export async function openServer(opts: ServerOptions & ClusterServerOptions): Promise<VantageServer> {
  if (!opts.storage && !opts.db && !opts.redis) return ready(createServer(opts));
  // The cluster parts opened before createServer.
  const store = opts.store ?? await Store.connect(opts.storeDir, { create: true, storage: opts.storage, db: opts.db });
  let server: VantageServer;
  let jobsDb: SqlDb | undefined;
  let uploadsDb: UploadsDb | undefined;
  let accessDb: SqlDb | undefined;
  let pubsub: PubSub | undefined;
  let remote: ServerOptions['remote'] | undefined;
  try {
    // Users, rights, workspaces and the change feed in the schema `access`; change streams and presence of
    // every replica through Redis pub-sub.
    const accessTarget = opts.accessDb ?? opts.db;
    accessDb = typeof accessTarget === 'string' ? await openAccessDb(accessTarget) : accessTarget;
    pubsub = opts.pubsub ? await opts.pubsub : opts.redis ? await openPubSub(opts.redis) : undefined;
    // Jobs in the schema `jobs` of the shared database: any replica can list and steer them.
    jobsDb = opts.jobsDb ?? (opts.db ? await openJobsDb(opts.db) : undefined);
    uploadsDb = opts.uploadsDb ?? (opts.db ? await UploadsDb.open(opts.db) : undefined);
    // OGC jobs' kernel tasks on the cluster's workers (through the queue, their data in the shared storage);
    // loaded only here: the embedded default does not pay for BullMQ and the AWS SDK.
    remote = opts.remote ?? (opts.redis && opts.storage ? (await (await import('@vantage/pipeline/cluster')).clusterKernelsFor({ redis: opts.redis, storage: opts.storage })) ?? undefined : undefined);
    server = createServer({ ...opts, store, jobsDb, uploadsDb, accessDb, pubsub, remote, catalogRefreshMs: opts.db ? CATALOG_REFRESH_MS : undefined, uploadsCluster: { storage: opts.storage, db: opts.db, redis: opts.redis } });
  } catch (e) {
    // createServer may have closed it already (a failure after the store was in use): the first error is the one to tell.
    await jobsDb?.close().catch(() => undefined);
    await uploadsDb?.close().catch(() => undefined);
    await accessDb?.close().catch(() => undefined);
    await pubsub?.close().catch(() => undefined);
    await remote?.close().catch(() => undefined);
    await store.close().catch(() => undefined);
    throw e;
  }
  return ready(server);
}

/** The server once its access database is open and migrated: a bad one is an error at start, not 500s later. */
async function ready(server: VantageServer): Promise<VantageServer> {
  try {
    await server.access.ready;
  } catch (e) {
    await server.close().catch(() => undefined);
    throw e;
  }
  return server;
}

/** How long a stopping server lets the requests in flight finish before it cuts their connections. */
export const DEFAULT_CLOSE_GRACE_MS = 5000;

export interface RunningServer {
  url: string;
  port: number;
  /**
   * Stops accepting connections, ends the change streams (server-sent events) at once, lets the requests in
   * flight finish for up to `graceMs` (default DEFAULT_CLOSE_GRACE_MS), cuts the connections still open
   * then, and closes the server (store, jobs, engine). Idle keep-alive connections close at once.
   */
  close(opts?: { graceMs?: number }): Promise<void>;
}

export interface VantageServer {
  app: express.Express;
  store: Store;
  /** Users, dataset rights, workspaces and share links (<storeDir>/access.sqlite). */
  access: AccessControl;
  /** The pipeline engine, jobs and processes behind /processes and /jobs. */
  engine: Engine;
  jobs: JobManager;
  catalog: ProcessCatalog;
  /** Resumable uploads at /api/uploads and the ingests they start (<storeDir>/uploads.sqlite). */
  uploads: UploadsService;
  listen(port?: number, host?: string): Promise<RunningServer>;
  /**
   * Closes the store, the job manager and the engine (listen's close() does this too). Jobs still running
   * stay "running" in the jobs database; the next server on this store resumes them.
   */
  close(): Promise<void>;
}

// One home for the headers of every response (the node fast path sets them too).
export { CSP };
function securityHeaders(_req: Request, res: Response, next: NextFunction): void {
  setSecurityHeaders(res);
  next();
}

const escapeHtml = (s: string): string =>
  s.replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]!);

async function notBuiltPage(store: Store, visible: (id: string) => Promise<boolean>): Promise<string> {
  const shown = [];
  for (const d of store.listDatasets()) if (await visible(d.id)) shown.push(d);
  const rows = shown.map((d) =>
    `<tr><td><a href="/api/datasets/${escapeHtml(d.id)}">${escapeHtml(d.id)}</a></td><td>${escapeHtml(d.name)}</td>` +
    `<td style="text-align:right">${d.pointCount.toLocaleString('en-US')}</td><td style="text-align:right">${d.nodeCount.toLocaleString('en-US')}</td>` +
    `<td>${escapeHtml(d.crs.epsg ? `EPSG:${d.crs.epsg}` : d.crs.source)}</td></tr>`).join('\n');
  return `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>Vantage</title>
<style>body{font:15px system-ui,sans-serif;margin:2rem;max-width:60rem}td,th{padding:.2rem .8rem;border-bottom:1px solid #ddd}code{background:#f3f3f3;padding:0 .3rem}</style>
</head><body>
<h1>Vantage</h1>
<p>The web viewer is not built yet (no <code>index.html</code> in the web root). Build it with
<code>npm run build -w @vantage/web</code>; the tile API is up: <a href="/api/datasets">/api/datasets</a>.</p>
<h2>Datasets</h2>
${rows ? `<table><tr><th>id</th><th>name</th><th>points</th><th>nodes</th><th>CRS</th></tr>\n${rows}</table>` : '<p>No datasets in this store yet.</p>'}
</body></html>
`;
}

/**
 * Dataset rights on pipeline plans run over HTTP: every node that uses a store (its definition says which
 * option and which right, `NodeDefinition.store`) uses this server's store; reading a dataset needs view
 * rights (else it does not exist for the caller), writing into it (a layer) needs edit rights.
 */
/**
 * Where the processes router answers (OGC API - Processes, and / for API clients): the principal is resolved
 * ahead of it (its rules read it synchronously), and only there (a static file needs no user).
 */
const PROCESS_PATHS = ['/processes', '/jobs', '/conformance', /^\/$/];

async function authorizePlan(access: AccessControl, registry: NodeRegistry, storeDir: string, req: Request, plan: unknown): Promise<void> {
  for (const { dataset: id, level } of registry.bindStore(plan, storeDir)) {
    if (level === 'view' && !(await access.canView(req, id))) throw new OgcException(404, 'invalid-input', `no dataset "${id}"`);
    if (level === 'edit' && !atLeast(await access.datasetLevel(req, id), 'edit')) throw new OgcException(403, 'forbidden', `storing a layer into dataset "${id}" needs edit rights on it`);
  }
}

export function createServer(opts: ServerOptions): VantageServer {
  const store = opts.store ?? Store.open(opts.storeDir, { create: false });
  const webRoot = path.resolve(opts.webRoot ?? DEFAULT_WEB_ROOT);
  const storeDir = path.resolve(opts.storeDir);
  const accessDb = opts.accessDb ?? path.join(storeDir, 'access.sqlite');
  const access = new AccessControl({
    ...(typeof accessDb === 'string' ? { db: accessDb } : { sql: accessDb }),
    pubsub: opts.pubsub,
    datasetExists: (id) => store.hasDataset(id),
    datasetCrs: (id) => store.getDataset(id)?.crs ?? null,
    documentedRoutes: () => [...tiles.routes, ...uploads.routes],
    measure: async (data, ctx) => {
      try {
        return await measure(store, data, ctx);
      } catch (e) {
        if (e instanceof MeasureError) throw new HttpError(e.status, e.code, e.message);
        throw e;
      }
    },
  });
  const tiles = createTileRouter(store, {
    access: {
      view: async (req, id) => { const v = await access.datasetView(req, id); return { canView: atLeast(v.level, 'view'), public: v.public }; },
      owner: async (id) => { const o = (await access.datasets.acl(id)).owner; const u = o ? await access.users.get(o) : undefined; return u ? { id: u.id, name: u.displayName } : null; },
      canViewWithLink: (req, id, token) => access.canViewWithLink(req, id, token),
      workspaceDatasets: async (req, id) => (await access.workspaces.require(await access.principal(req), id, 'view')).ws.datasets,
    },
  });
  const pipelineDirs = (opts.pipelineDirs ?? [DEFAULT_PIPELINE_DIR, path.join(storeDir, 'pipelines')]).map((d) => path.resolve(d));
  let engine: Engine, jobs: JobManager, catalog: ProcessCatalog, processes: ProcessesRouter, uploads: UploadsService;
  try {
    const registry = opts.registry ?? builtinRegistry();
    engine = new Engine({ registry, threads: opts.pipelineThreads, remote: opts.remote });
    jobs = new JobManager({
      engine, db: opts.jobsDb, dbPath: path.join(storeDir, 'jobs.sqlite'),
      // Cluster mode: the datasets a plan reads or writes are downloaded to this host before it runs (its
      // stages open them through the store's synchronous paths); the embedded store has them: no hook.
      prepare: store.storage ? (plan) => materializePlan(store, registry, storeDir, plan) : undefined,
    });
    catalog = new ProcessCatalog(pipelineDirs, registry);
    processes = createProcessesRouter({
      catalog, jobs,
      access: {
        // Resolved by access.identify() ahead of the processes router (its rules are synchronous).
        user: (req) => { const u = access.known(req).user; return u ? { id: u.id, name: u.username, admin: u.role === 'admin' } : null; },
        authorizePlan: (req, plan) => authorizePlan(access, registry, storeDir, req, plan),
      },
      syncLimitPoints: opts.syncLimitPoints,
      syncTimeoutMs: opts.syncTimeoutMs,
      dataRoots: opts.dataRoots ?? [path.join(storeDir, 'files')],
      storeDir, userFolders: path.join(storeDir, 'files'),
      deniedPaths: pipelineDirs,
      maxJobsPerUser: opts.maxJobsPerUser,
      quotaBytes: opts.quotaBytes,
      landing: { links: [{ href: '/api/openapi.json', rel: 'service-desc', type: 'application/vnd.oai.openapi+json;version=3.1', title: 'the Vantage REST API: tiles, users, rights, workspaces (OpenAPI 3.1)' }] },
    });
    // Jobs a previous server on this store left running (it died or was stopped): rerun or give up.
    // (sqlite: done within this tick's microtasks, before listen() answers.)
    void jobs.recover().then((recovered) => {
      if (recovered.resumed.length) console.error(`vantage server: resumed ${recovered.resumed.length} interrupted job(s): ${recovered.resumed.join(', ')}`);
      if (recovered.failed.length) console.error(`vantage server: marked ${recovered.failed.length} interrupted job(s) failed: ${recovered.failed.join(', ')}`);
    }, (e: Error) => console.error(`vantage server: recovering interrupted jobs failed: ${e.message}`));
    uploads = createUploads({ store, storeDir, access, db: opts.uploadsDb, quotaBytes: opts.quotaBytes, maxUploadBytes: opts.maxUploadBytes, ingestWorkers: opts.ingestWorkers, cluster: opts.uploadsCluster, ...opts.uploadsTiming });
    // Uploads whose verification or ingest a previous server left unfinished start again.
    void uploads.recover().then((up) => {
      if (up.resumed.length) console.error(`vantage server: restarted the ingest of ${up.resumed.length} upload(s): ${up.resumed.join(', ')}`);
    }, (e: Error) => console.error(`vantage server: resuming interrupted uploads failed: ${e.message}`));
  } catch (e) {
    tiles.close();
    void access.close();
    store.close();
    throw e;
  }
  const app = express();
  app.disable('x-powered-by');
  app.set('etag', false); // the API sets its own ETags; static files get theirs from express.static
  app.use(securityHeaders);
  // Who is asking, CSRF and origin checks for every state-changing request; then the collaborative API.
  app.use(access.guard());
  app.use(access.router());
  // tus at /api/uploads and the upload status API, before the tile router's /api 404.
  app.use(uploads.router);
  app.use(tiles);
  // The tile router answers every /api path; this is a safety net should it ever fall through.
  app.use('/api', (_req, res) => sendHttpError(res, new HttpError(404, 'not_found', 'no such API endpoint')));
  app.use('/api', apiErrorHandler);
  // OGC API - Processes: /conformance, /processes…, /jobs…, and / for API clients (the landing page; browsers
  // fall through to the viewer), before the static files and the SPA fallback.
  app.use(PROCESS_PATHS, access.identify());
  app.use(processes);

  const THIN_PAGES: Record<string, string> = { '/thin': 'thin.html', '/xr': 'xr.html' };
  const hasIndex = (): boolean => fs.existsSync(path.join(webRoot, 'index.html'));
  app.use(express.static(webRoot, {
    index: 'index.html',
    dotfiles: 'ignore',
    redirect: false,
    setHeaders: (res, file) => {
      // Vite puts content-hashed files under assets/: cache them for good; the rest revalidates.
      if (file.includes(`${path.sep}assets${path.sep}`)) res.setHeader('Cache-Control', 'public, max-age=31536000, immutable');
      else res.setHeader('Cache-Control', 'no-cache');
    },
  }));
  app.get('/{*path}', (req, res, next) => {
    if (hasIndex()) {
      // Client-side routes (no file extension) get the viewer's index.html; /thin and /xr their own pages (the
      // phone viewer and the WebXR viewer of server-rendered panoramas).
      if (path.extname(req.path) || !req.accepts('html')) return next();
      res.setHeader('Cache-Control', 'no-cache');
      const page = THIN_PAGES[req.path.replace(/\/+$/, '')];
      if (page && fs.existsSync(path.join(webRoot, page))) return res.sendFile(path.join(webRoot, page));
      return res.sendFile(path.join(webRoot, 'index.html'));
    }
    if (req.path !== '/' && req.path !== '/index.html') return next();
    res.setHeader('Cache-Control', 'no-store');
    notBuiltPage(store, (id) => access.canView(req, id)).then((page) => res.type('html').send(page), next);
  });
  app.use((_req: Request, res: Response) => {
    res.status(404).type('text/plain').send('Not found\n');
  });
  app.use((err: unknown, _req: Request, res: Response, _next: NextFunction) => {
    const status = (err as { status?: number })?.status;
    if (res.headersSent) return res.destroy();
    if (status && status >= 400 && status < 500) return res.status(status).type('text/plain').send(`${http.STATUS_CODES[status] ?? 'Error'}\n`);
    console.error('vantage server: internal error:', err);
    res.status(500).type('text/plain').send('Internal server error\n');
  });

  // Cluster mode: publications and deletions made elsewhere become visible here (store.refresh is one read when
  // nothing changed); a failed refresh is retried at the next tick.
  let refreshing: Promise<unknown> | null = null;
  const refreshTimer = opts.catalogRefreshMs ? setInterval(() => {
    if (refreshing || closing) return;
    refreshing = store.refresh().catch((e) => console.error(`vantage server: catalog refresh failed (retrying): ${(e as Error).message}`)).finally(() => { refreshing = null; });
  }, opts.catalogRefreshMs) : null;
  refreshTimer?.unref();
  let closing: Promise<void> | null = null;
  const close = (): Promise<void> => {
    closing ??= (async () => {
      if (refreshTimer) clearInterval(refreshTimer);
      await refreshing;
      processes.close();
      tiles.close();
      try {
        await uploads.close();
        await jobs.close();
        await engine.close();
        await opts.remote?.close();
      } finally {
        await access.close();
        store.close();
      }
    })();
    return closing;
  };

  return {
    app,
    store,
    access,
    engine,
    jobs,
    catalog,
    uploads,
    close,
    listen(port = 8080, host = '127.0.0.1') {
      return new Promise((resolve, reject) => {
        // Node payloads (the bulk of the traffic) skip express; everything else goes through it.
        const inflight = new Set<http.ServerResponse>();
        let draining = false;
        const server = http.createServer({ keepAliveTimeout: 65_000 }, (req, res) => {
          inflight.add(res);
          res.once('close', () => {
            inflight.delete(res);
            // Closing: the connection this response leaves idle closes too (once Node has marked it idle).
            if (draining) setImmediate(() => server.closeIdleConnections());
          });
          if (draining) res.setHeader('Connection', 'close');
          if (!tiles.fastNode(req, res)) app(req, res);
        });
        let stopping: Promise<void> | undefined;
        server.once('error', reject);
        server.listen(port, host, () => {
          server.off('error', reject);
          const addr = server.address() as AddressInfo;
          const shown = addr.family === 'IPv6' || host.includes(':') ? `[${addr.address}]` : addr.address;
          resolve({
            url: `http://${shown}:${addr.port}`,
            port: addr.port,
            close: (o = {}) => (stopping ??= new Promise<void>((done) => {
              draining = true;
              // Change streams never end by themselves: end them now, telling the clients why (they reconnect
              // later or elsewhere); any other event stream just ends. A write after the end is ignored.
              access.streams.closeAll('server_stopping');
              for (const res of inflight) {
                if (String(res.getHeader('content-type') ?? '').startsWith('text/event-stream')) {
                  res.on('error', () => {});
                  if (!res.writableEnded) res.end();
                } else if (!res.headersSent) {
                  res.setHeader('Connection', 'close');
                }
              }
              const cut = setTimeout(() => server.closeAllConnections(), o.graceMs ?? DEFAULT_CLOSE_GRACE_MS);
              server.close(() => {
                clearTimeout(cut);
                void close().then(done, (e) => {
                  console.error('vantage server: error while closing:', e);
                  done();
                });
              });
              server.closeIdleConnections();
            })),
          });
        });
      });
    },
  };
}
