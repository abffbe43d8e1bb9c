/**
 * What every OGC route shares: the catalog and jobs, the settings, the caller's rules (rules.ts), and the
 * documents and answers built on them (links, job status and results, JSON answers, validation errors, the
 * process or job a path names, waiting for a job).
 */
import type { Request, Response } from 'express';
import type { z } from 'zod';
import type { JobManager, JobRecord, JobState } from '@vantage/pipeline';
import { PROCESS_ID_RE, type ProcessCatalog, type SavedProcess } from './catalog.ts';
import { OgcException, sendException, type ExceptionIssue } from './errors.ts';
import { DEFAULT_SYNC_LIMIT_POINTS, DEFAULT_SYNC_TIMEOUT_MS, type ProcessesRouterOptions } from './options.ts';
import { userRules, type UserRules } from './rules.ts';
import { UUID_RE } from './schemas.ts';

export const REL = {
  execute: 'http://www.opengis.net/def/rel/ogc/1.0/execute',
  results: 'http://www.opengis.net/def/rel/ogc/1.0/results',
  jobList: 'http://www.opengis.net/def/rel/ogc/1.0/job-list',
  processes: 'http://www.opengis.net/def/rel/ogc/1.0/processes',
  conformance: 'http://www.opengis.net/def/rel/ogc/1.0/conformance',
};

export type OgcStatus = 'accepted' | 'running' | 'successful' | 'failed' | 'dismissed';

/** OGC status of a job state: paused jobs are "running" (message "paused", vantage:state "paused"). */
export function ogcStatus(s: JobState): OgcStatus {
  return s === 'paused' ? 'running' : s;
}

export function zodIssues(e: z.ZodError, prefix = ''): ExceptionIssue[] {
  return e.issues.map((i) => {
    const p = i.path.map((x) => (typeof x === 'number' ? `[${x}]` : String(x))).join('.').replace(/\.\[/g, '[');
    const message = i.code === 'unrecognized_keys' ? `unknown field${i.keys.length > 1 ? 's' : ''} ${i.keys.map((k) => `"${k}"`).join(', ')}` : i.message;
    return { path: [prefix, p].filter(Boolean).join('.') || '(body)', message };
  });
}

export const issueText = (issues: ExceptionIssue[]): string => issues.map((i) => `${i.path}: ${i.message}`).join('; ');

export /** JSON, unless the client ranks HTML higher (a browser); no Accept or Accept: *\/* is JSON. */
function prefers(req: Request): 'json' | 'html' {
  return req.accepts(['application/json', 'text/html']) === 'text/html' ? 'html' : 'json';
}

function dropNulls<T extends Record<string, unknown>>(o: T): T {
  for (const k of Object.keys(o)) if (o[k] === null || o[k] === undefined) delete o[k];
  return o;
}

export interface OgcContext extends UserRules {
  opts: ProcessesRouterOptions;
  catalog: ProcessCatalog;
  jobs: JobManager;
  syncLimitPoints: number;
  syncTimeoutMs: number;
  dismissWaitMs: number;
  /** Set by the router's close(): new requests get 503. */
  closed: boolean;
  /** Synchronous executions waiting for their jobs; close() answers them (201). */
  waiting: Set<() => void>;
  link(href: string, rel: string, title?: string, type?: string): Record<string, unknown>;
  /** The router's mount point (links are built from it). */
  base(req: Request): string;
  statusInfo(req: Request, j: JobRecord): Record<string, unknown>;
  results(req: Request, j: JobRecord): Record<string, unknown>;
  send(res: Response, status: number, body: unknown, headers?: Record<string, string>): void;
  parse<S extends z.ZodType>(schema: S, value: unknown, kind: 'invalid-parameter-value' | 'invalid-body', prefix?: string): z.output<S>;
  processOf(req: Request): SavedProcess;
  jobOf(req: Request): Promise<JobRecord>;
  waitFor(id: string, ms: number): Promise<JobRecord | null>;
  /** The 405 handler of a path that answers only `allow`. */
  notAllowed(allow: string): (req: Request, res: Response) => void;
}

export function createOgcContext(opts: ProcessesRouterOptions): OgcContext {
  const { catalog, jobs } = opts;
  const syncLimitPoints = opts.syncLimitPoints ?? DEFAULT_SYNC_LIMIT_POINTS;
  const syncTimeoutMs = opts.syncTimeoutMs ?? DEFAULT_SYNC_TIMEOUT_MS;
  const dismissWaitMs = opts.dismissWaitMs ?? 5_000;
  const waiting = new Set<() => void>();
  const rules = userRules(opts, jobs);
  const { failure, jobScope } = rules;

  const link = (href: string, rel: string, title?: string, type = 'application/json') => dropNulls({ href, rel, type, title });

  // ---- helpers bound to the request's mount point ----
  const base = (req: Request): string => req.baseUrl;

  function statusInfo(req: Request, j: JobRecord): Record<string, unknown> {
    const b = base(req);
    const links = [
      link(`${b}/jobs/${j.id}`, 'self', 'job status'),
      link(`${b}/processes/${j.processId}`, 'up', 'process description'),
    ];
    if (j.state === 'successful') links.push(link(`${b}/jobs/${j.id}/results`, REL.results, 'job results'));
    return dropNulls({
      jobID: j.id,
      processID: j.processId,
      type: 'process',
      status: ogcStatus(j.state),
      message: j.state === 'failed' ? failure(req, j) : j.message,
      progress: Math.max(0, Math.min(100, Math.round(j.progress))),
      created: j.created,
      started: j.started,
      finished: j.finished,
      updated: j.updated,
      'vantage:state': j.state,
      'vantage:attempts': j.attempts,
      'vantage:nodes': j.detail?.nodes?.map((n) => ({ id: n.id, type: n.type, phase: n.phase, progress: Math.round(n.fraction * 100), pointsIn: n.pointsIn, pointsOut: n.pointsOut })),
      links,
    });
  }

  function results(req: Request, j: JobRecord): Record<string, unknown> {
    const b = base(req);
    const outputs: Record<string, unknown> = { ...(j.results ?? {}) };
    if (j.detail) outputs.summary = { elapsedMs: Math.round(j.detail.elapsedMs), nodes: j.detail.nodes };
    return {
      jobID: j.id,
      processID: j.processId,
      status: 'successful',
      outputs,
      links: [
        link(`${b}/jobs/${j.id}/results`, 'self', 'job results'),
        link(`${b}/jobs/${j.id}`, 'status', 'job status'),
      ],
    };
  }

  const send = (res: Response, status: number, body: unknown, headers: Record<string, string> = {}): void => {
    res.status(status);
    res.setHeader('Cache-Control', 'no-store');
    for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
    res.json(body);
  };

  function parse<S extends z.ZodType>(schema: S, value: unknown, kind: 'invalid-parameter-value' | 'invalid-body', prefix = ''): z.output<S> {
    const r = schema.safeParse(value);
    if (r.success) return r.data;
    const issues = zodIssues(r.error, prefix);
    throw new OgcException(400, kind, issueText(issues), { issues });
  }

  function processOf(req: Request): SavedProcess {
    const id = String(req.params.processId ?? '');
    const p = PROCESS_ID_RE.test(id) ? catalog.get(id) : undefined;
    if (!p) throw new OgcException(404, 'no-such-process', PROCESS_ID_RE.test(id) ? `there is no process "${id}"` : 'a process id is 1-64 lowercase letters, digits, "_" or "-"');
    return p;
  }

  async function jobOf(req: Request): Promise<JobRecord> {
    const id = String(req.params.jobId ?? '');
    const j = UUID_RE.test(id) ? await jobs.get(id.toLowerCase()) : undefined;
    const scope = jobScope(req);
    if (!j || (scope.owner !== undefined && j.owner !== scope.owner)) throw new OgcException(404, 'no-such-job', UUID_RE.test(id) ? `there is no job ${id}` : 'a job id is a UUID');
    return j;
  }

  function waitFor(id: string, ms: number): Promise<JobRecord | null> {
    return new Promise((resolve) => {
      let done = false;
      const finish = (r: JobRecord | null) => {
        if (done) return;
        done = true;
        clearTimeout(t);
        waiting.delete(cancel);
        resolve(r);
      };
      const cancel = () => finish(null);
      const t = setTimeout(cancel, ms);
      waiting.add(cancel);
      jobs.wait(id).then(finish, () => finish(null));
    });
  }

  const notAllowed = (allow: string) => (_req: Request, res: Response) => {
    sendException(res, new OgcException(405, 'method-not-allowed', `use ${allow}`), { Allow: allow });
  };

  return {
    ...rules, opts, catalog, jobs, syncLimitPoints, syncTimeoutMs, dismissWaitMs, closed: false, waiting,
    link, base, statusInfo, results, send, parse, processOf, jobOf, waitFor, notAllowed,
  };
}
