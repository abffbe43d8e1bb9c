/**
 * OGC API - Processes 1.0 (Core, OGC process description, JSON, OpenAPI 3.0, job list, dismiss) over the
 * pipeline engine, with the OGC API - Common landing page on `/` (by content negotiation: browsers keep the
 * web viewer) and the API definition on `/openapi`: saved plans are processes (ProcessCatalog), executions
 * are jobs (JobManager). Extra, not OGC: POST /jobs/{id}/pause and /jobs/{id}/resume.
 *
 * Execution is synchronous by default: the request waits for the job and answers 200 with its results.
 * It answers 201 (Location: /jobs/{id}, Preference-Applied: respond-async) with a status document instead
 * when the client sends `Prefer: respond-async`, when the plan's readers announce more than
 * `syncLimitPoints` points (LAS headers, dataset selections), or when the job runs longer than `syncTimeoutMs`.
 *
 * With users (`access`), each user's file inputs live in their own folder (`userFolders`), and per-user
 * quotas bound the jobs they run at once (429) and the bytes their folder holds (413).
 *
 * A module per resource (routes/: discovery, processes, execution, jobs) over one context (context.ts: the
 * catalog, jobs and settings; rules.ts: the caller's folder, file inputs, quotas and visible jobs).
 */
import { Router, type NextFunction, type Request, type Response } from 'express';
import { createOgcContext } from './context.ts';
import { OgcException, sendException } from './errors.ts';
import { DEFAULT_BODY_LIMIT, type ProcessesRouter, type ProcessesRouterOptions } from './options.ts';
import { discoveryRoutes } from './routes/discovery.ts';
import { executionRoutes } from './routes/execution.ts';
import { jobRoutes } from './routes/jobs.ts';
import { processRoutes } from './routes/processes.ts';

export {
  DEFAULT_BODY_LIMIT, DEFAULT_MAX_JOBS_PER_USER, DEFAULT_QUOTA_BYTES, DEFAULT_SYNC_LIMIT_POINTS, DEFAULT_SYNC_TIMEOUT_MS,
  type ProcessesRouter, type ProcessesRouterOptions,
} from './options.ts';
export { ogcStatus } from './context.ts';
export { CONFORMANCE } from './routes/discovery.ts';

export function createProcessesRouter(opts: ProcessesRouterOptions): ProcessesRouter {
  const c = createOgcContext(opts);
  const router = Router({ strict: false, caseSensitive: true });

  router.use(['/conformance', '/openapi', '/processes', '/jobs'], (_req, res, next) => {
    if (c.closed) return sendException(res, new OgcException(503, 'unavailable', 'the server is shutting down'));
    next();
  });
  // In this order: express matches routes as they are added.
  discoveryRoutes(router, c);
  processRoutes(router, c);
  executionRoutes(router, c);
  jobRoutes(router, c);

  router.all(['/processes/{*rest}', '/jobs/{*rest}'], (_req, res) => {
    sendException(res, new OgcException(404, 'not-found', 'no such endpoint'));
  });

  router.use((err: unknown, _req: Request, res: Response, _next: NextFunction) => {
    if (err instanceof OgcException) return sendException(res, err);
    const e = err as { status?: number; statusCode?: number; type?: string };
    const status = e?.status ?? e?.statusCode;
    if (e?.type === 'entity.too.large' || status === 413) return sendException(res, new OgcException(413, 'payload-too-large', `the request body is larger than ${opts.bodyLimit ?? DEFAULT_BODY_LIMIT} bytes`));
    if (e?.type === 'entity.parse.failed') return sendException(res, new OgcException(400, 'invalid-body', 'the request body is not valid JSON (an object is expected)'));
    if (e?.type === 'encoding.unsupported' || e?.type === 'charset.unsupported' || status === 415) return sendException(res, new OgcException(415, 'unsupported-media-type', 'unsupported content encoding or charset (send UTF-8 JSON)'));
    if (err instanceof URIError) return sendException(res, new OgcException(400, 'invalid-parameter-value', 'malformed URL (bad percent-encoding)'));
    if (status && status >= 400 && status < 500) return sendException(res, new OgcException(status, 'invalid-body', 'bad request'));
    console.error('vantage processes: internal error:', err);
    sendException(res, new OgcException(500, 'internal-error', 'internal server error'));
  });

  return Object.assign(router, {
    close() {
      c.closed = true;
      for (const w of [...c.waiting]) w();
    },
  });
}
