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
 */
import express, { Router, type NextFunction, type Request, type Response } from 'express';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { z } from 'zod';
import { FINAL_STATES, PlanError, type JobManager, type JobRecord, type JobState, type PlanIssue } from '@vantage/pipeline';
import { PROCESS_ID_RE, type ProcessCatalog, type ProcessDescription, type SavedProcess } from './catalog.ts';
import { OgcException, clientMessage, sendException, type ExceptionIssue } from './errors.ts';
import { OPENAPI_MEDIA_TYPE, openapiDocument, openapiHtml } from './openapi.ts';
import { checkPathInputs, folderBytes, type PathPolicy } from './paths.ts';
import { ExecuteBody, FormatQuery, JobListQuery, LandingQuery, OGC_STATUSES, OpenApiQuery, UUID_RE } from './schemas.ts';

export const DEFAULT_SYNC_LIMIT_POINTS = 2_000_000;
export const DEFAULT_SYNC_TIMEOUT_MS = 30_000;
export const DEFAULT_BODY_LIMIT = 1024 * 1024;
/** Jobs a user may have accepted, running or paused at once. */
export const DEFAULT_MAX_JOBS_PER_USER = 2;
/** Bytes a user's folder may hold before their executions are refused: 10 GiB. */
export const DEFAULT_QUOTA_BYTES = 10 * 2 ** 30;

export const CONFORMANCE = [
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/core',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/landing-page',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/json',
  'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/oas30',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/ogc-process-description',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/json',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/oas30',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/job-list',
  'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/dismiss',
];

const REL = {
  execute: 'http://www.opengis.net/def/rel/ogc/1.0/execute',
  results: 'http://www.opengis.net/def/rel/ogc/1.0/results',
  jobList: 'http://www.opengis.net/def/rel/ogc/1.0/job-list',
  processes: 'http://www.opengis.net/def/rel/ogc/1.0/processes',
  conformance: 'http://www.opengis.net/def/rel/ogc/1.0/conformance',
};

export interface ProcessesRouterOptions {
  catalog: ProcessCatalog;
  jobs: JobManager;
  /** Executions whose readers announce more points than this run asynchronously. Default 2 000 000. */
  syncLimitPoints?: number;
  /** A synchronous execution still running after this long turns asynchronous (201). Default 30 000 ms. */
  syncTimeoutMs?: number;
  /**
   * Folders that file inputs (node options marked with `fileOption`) must lie in (relative values resolve
   * against the first). Default none: every file input is refused. With `userFolders`, only administrators
   * may name files anywhere in them.
   */
  dataRoots?: string[];
  /** Files or folders inside the data roots that file inputs may never name (e.g. the plan folders). */
  deniedPaths?: string[];
  /**
   * The store folder: file inputs inside it are refused, except in `userFolders` (its files area): its
   * datasets, catalog and databases are written by the server alone.
   */
  storeDir?: string;
  /**
   * Per-user folders (needs `access`): a user's file inputs resolve in and must lie in `<userFolders>/<name>`
   * (created on first use); administrators' resolve in theirs too but may name files in every data root.
   */
  userFolders?: string;
  /** Jobs a user (not an administrator) may have accepted, running or paused at once; more: 429. Default 2. */
  maxJobsPerUser?: number;
  /** Bytes a user's folder (not an administrator's jobs) may hold; at or over it executions get 413. Default 10 GiB. */
  quotaBytes?: number;
  /** The landing page's title and description, and links to add to it (e.g. another API's definition). */
  landing?: { title?: string; description?: string; links?: { href: string; rel: string; type: string; title?: string }[] };
  /** Largest execution request body in bytes (larger: 413). Default 1 MiB. */
  bodyLimit?: number;
  /** How long DELETE /jobs/{id} waits for a running job to stop before it answers. Default 5 000 ms. */
  dismissWaitMs?: number;
  /** The user a job is recorded for (JobRecord.owner). Default: none. */
  owner?: (req: Request) => string | null;
  /**
   * Rights. With it, executing needs a user (401 otherwise), a plan is checked before it runs (throw an
   * OgcException to refuse it: e.g. a dataset the user may not read), and jobs are seen only by their owner
   * and administrators (others get 404, as for a job that does not exist).
   */
  access?: {
    user(req: Request): { id: string; name: string; admin: boolean } | null;
    authorizePlan(req: Request, plan: unknown): void;
  };
}

export type ProcessesRouter = Router & {
  /** New requests get 503; synchronous executions still waiting answer 201 (their jobs carry on). */
  close(): void;
};

type OgcStatus = 'accepted' | 'running' | 'successful' | 'failed' | 'dismissed';

/** OGC status of a job state: paused jobs are "running" (message "paused", vantage:state "paused"). */
export function ogcStatus(s: JobState): OgcStatus {
  return s === 'paused' ? 'running' : s;
}

const STATES_OF: Record<OgcStatus, JobState[]> = {
  accepted: ['accepted'], running: ['running', 'paused'], successful: ['successful'], failed: ['failed'], dismissed: ['dismissed'],
};

const QUALIFIED_KEYS = new Set(['value', 'mediaType', 'encoding', 'schema']);
const REFERENCE_KEYS = new Set(['href', 'type', 'rel', 'title', 'hreflang']);

/** OGC qualified input values ({ "value": x, "mediaType": … }) become x; references (href) are refused. */
function unwrapInputs(inputs: Record<string, unknown>, issues: ExceptionIssue[]): Record<string, unknown> {
  const out: Record<string, unknown> = {};
  for (const [k, v] of Object.entries(inputs)) {
    if (v && typeof v === 'object' && !Array.isArray(v)) {
      const keys = Object.keys(v);
      if ('value' in v && keys.every((x) => QUALIFIED_KEYS.has(x))) { out[k] = (v as { value: unknown }).value; continue; }
      if ('href' in v && keys.every((x) => REFERENCE_KEYS.has(x))) {
        issues.push({ path: `inputs.${k}`, input: k, message: `"${k}": inputs by reference (href) are not supported; pass the value` });
        continue;
      }
    }
    out[k] = v;
  }
  return out;
}

function zodIssues(e: z.ZodError, prefix = ''): ExceptionIssue[] {
  return e.issues.map((i) => {
    const p = i.path.map((x) => (typeof x === 'number' ? `[${x}]` : String(x))).join('.').replace(/\.\[/g, '[');
    const message = i.code === 'unrecognized_keys' ? `unknown field${i.keys.length > 1 ? 's' : ''} ${i.keys.map((k) => `"${k}"`).join(', ')}` : i.message;
    return { path: [prefix, p].filter(Boolean).join('.') || '(body)', message };
  });
}

const issueText = (issues: ExceptionIssue[]): string => issues.map((i) => `${i.path}: ${i.message}`).join('; ');

/** Plan issues (nodes.<node>.options.<option>…) named by the input they concern. */
function planIssues(e: PlanError, desc: ProcessDescription): ExceptionIssue[] {
  return e.issues.map((i: PlanIssue) => {
    const m = /^nodes\.([^.[\]]+)\.options\.([^.[\]]+)/.exec(i.path);
    const input = m && desc.inputs[`${m[1]}.${m[2]}`] ? `${m[1]}.${m[2]}` : undefined;
    return input ? { path: `inputs.${input}`, input, message: i.message } : { path: i.path, message: i.message };
  });
}

function prefersAsync(req: Request): boolean {
  const h = req.headers.prefer;
  const values = Array.isArray(h) ? h : h ? [h] : [];
  return values.some((v) => v.split(',').some((p) => p.split(';')[0].trim().toLowerCase() === 'respond-async'));
}

/** JSON, unless the client ranks HTML higher (a browser); no Accept or Accept: *\/* is JSON. */
function prefers(req: Request): 'json' | 'html' {
  return req.accepts(['application/json', 'text/html']) === 'text/html' ? 'html' : 'json';
}

function hasBody(req: Request): boolean {
  const len = req.headers['content-length'];
  return req.headers['transfer-encoding'] !== undefined || (len !== undefined && len !== '0');
}

/**
 * Job messages come from node errors and may name files: paths inside a data root are shown relative to
 * it (the first root holding them, as relative inputs resolve: the caller's folder first), the store folder
 * as <store>, the engine's scratch folders as <tmp>.
 */
function scrubPaths(message: string, roots: string[], store?: string): string {
  const real = (p: string) => { try { return fs.realpathSync(path.resolve(p)); } catch { return path.resolve(p); } };
  const both = (p: string) => [...new Set([real(p), path.resolve(p)])];
  let m = message;
  for (const p of [...new Set(roots.flatMap(both))]) m = m.split(p + path.sep).join('');
  for (const s of store ? both(store) : []) m = m.split(s + path.sep).join('<store>/').split(s).join('<store>');
  for (const t of both(os.tmpdir())) m = m.split(t + path.sep).join('<tmp>/');
  return m;
}

function dropNulls<T extends Record<string, unknown>>(o: T): T {
  for (const k of Object.keys(o)) if (o[k] === null || o[k] === undefined) delete o[k];
  return o;
}

export function createProcessesRouter(opts: ProcessesRouterOptions): ProcessesRouter {
  const { catalog, jobs } = opts;
  const syncLimitPoints = opts.syncLimitPoints ?? DEFAULT_SYNC_LIMIT_POINTS;
  const syncTimeoutMs = opts.syncTimeoutMs ?? DEFAULT_SYNC_TIMEOUT_MS;
  const dismissWaitMs = opts.dismissWaitMs ?? 5_000;
  const dataRoots = opts.dataRoots ?? [];
  const store = opts.storeDir && opts.userFolders ? { dir: opts.storeDir, files: opts.userFolders } : undefined;
  const maxJobsPerUser = opts.maxJobsPerUser ?? DEFAULT_MAX_JOBS_PER_USER;
  const quotaBytes = opts.quotaBytes ?? DEFAULT_QUOTA_BYTES;
  const waiting = new Set<() => void>();
  let closed = false;

  const router = Router({ strict: false, caseSensitive: true });
  const json = express.json({ limit: opts.bodyLimit ?? DEFAULT_BODY_LIMIT, strict: true, type: () => true });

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

  const failure = (req: Request, j: JobRecord): string => {
    const home = homeOf(req);
    return clientMessage(scrubPaths(j.message, [...(home ? [home] : []), ...dataRoots, ...(opts.userFolders ? [opts.userFolders] : [])], opts.storeDir));
  };

  /** The caller's own folder (per-user folders), or null. */
  function homeOf(req: Request): string | null {
    const u = opts.access?.user(req);
    return u && opts.userFolders ? path.join(opts.userFolders, u.name) : null;
  }

  /** Where the caller's file inputs may lie: their folder (administrators: every data root too). */
  function policyFor(req: Request): PathPolicy {
    const denied = opts.deniedPaths ?? [];
    const u = opts.access?.user(req);
    const home = homeOf(req);
    if (!u || !home) return { roots: dataRoots, denied, store };
    fs.mkdirSync(home, { recursive: true });
    const name = `your folder (${path.basename(opts.userFolders!)}/${u.name})`;
    if (!u.admin) return { roots: [home], base: home, denied, store, rootsName: name };
    return { roots: [...dataRoots, opts.userFolders!], base: home, denied, store, rootsName: "the server's data folders" };
  }

  /**
   * Quotas of a user (not an administrator): 413 while their folder holds `quotaBytes` or more, 429 while
   * they have `maxJobsPerUser` jobs that have not finished. Checked in the same write transaction that
   * records the job, so parallel requests — to this or another server process on the store — cannot both
   * take the last place.
   */
  function submitWithinQuota(req: Request, plan: unknown, submit: () => JobRecord): JobRecord {
    const u = opts.access?.user(req);
    if (!u || u.admin) return submit();
    const home = homeOf(req);
    if (home && quotaBytes < Infinity) {
      const used = folderBytes(home, quotaBytes);
      if (used >= quotaBytes) {
        throw new OgcException(413, 'disk-quota-exceeded',
          `your folder holds ${used} bytes, at or over its quota of ${quotaBytes} bytes: delete files from it before running more jobs`,
          { quotaBytes, usedBytes: used });
      }
    }
    if (maxJobsPerUser === Infinity) return submit();
    return jobs.db.transaction(() => {
      const active = jobs.list({ owner: u.id, states: ['accepted', 'running', 'paused'], limit: maxJobsPerUser }).length;
      if (active >= maxJobsPerUser) {
        throw new OgcException(429, 'too-many-jobs',
          `you already have ${active} jobs accepted, running or paused, the most a user may have (${maxJobsPerUser}): wait for one to finish, or dismiss one with DELETE /jobs/{jobId}`,
          { limit: maxJobsPerUser, running: active });
      }
      return submit();
    }).immediate();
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

  /** Jobs the request may see: all without access control; its own (administrators: all) with it. */
  function jobScope(req: Request): { owner?: string } {
    if (!opts.access) return {};
    const u = opts.access.user(req);
    if (!u) return { owner: '\u0000nobody' };
    return u.admin ? {} : { owner: u.id };
  }

  function jobOf(req: Request): JobRecord {
    const id = String(req.params.jobId ?? '');
    const j = UUID_RE.test(id) ? jobs.get(id.toLowerCase()) : undefined;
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

  router.use(['/conformance', '/openapi', '/processes', '/jobs'], (_req, res, next) => {
    if (closed) return sendException(res, new OgcException(503, 'unavailable', 'the server is shutting down'));
    next();
  });

  // ---- discovery ----
  const title = opts.landing?.title ?? 'Vantage';
  const description = opts.landing?.description ??
    'Massive LiDAR point clouds: pipeline plans (outlier removal, normals, voxel grids, …) run as OGC API - Processes jobs.';

  /**
   * `/` is the landing page for API clients and the web viewer for browsers: JSON unless the client prefers
   * HTML (a browser's Accept: text/html…); `?f=json` / `?f=html` decide outright. OGC clients send
   * application/json or Accept: *\/* (OWSLib), so JSON comes first.
   */
  router.get('/', (req, res, next) => {
    res.vary('Accept');
    const { f } = parse(LandingQuery, { f: req.query.f }, 'invalid-parameter-value');
    if ((f ?? prefers(req)) === 'html') return next();
    // Absolute links here: clients start from this document and some (OWSLib) fetch its hrefs as they are.
    const b = `${req.protocol}://${req.get('host') ?? 'localhost'}${base(req)}`;
    send(res, 200, {
      title,
      description,
      links: [
        link(`${b}/`, 'self', 'this document'),
        link(`${b}/?f=html`, 'alternate', 'the web viewer', 'text/html'),
        link(`${b}/openapi`, 'service-desc', 'the API definition (OpenAPI 3.0)', OPENAPI_MEDIA_TYPE),
        link(`${b}/openapi?f=html`, 'service-doc', 'the API documentation', 'text/html'),
        link(`${b}/conformance`, REL.conformance, 'conformance classes'),
        link(`${b}/processes`, REL.processes, 'processes'),
        link(`${b}/jobs`, REL.jobList, 'jobs'),
        ...(opts.landing?.links ?? []).map((l) => ({ ...l, href: l.href.startsWith('/') ? `${b}${l.href}` : l.href })),
      ],
    });
  });

  const apiDoc = openapiDocument({ title, description });
  router.route('/openapi')
    .get((req, res) => {
      const { f } = parse(OpenApiQuery, req.query, 'invalid-parameter-value');
      res.vary('Accept');
      if ((f ?? prefers(req)) === 'html') {
        res.setHeader('Cache-Control', 'no-cache');
        return res.type('html').send(openapiHtml(apiDoc));
      }
      res.setHeader('Cache-Control', 'no-cache');
      res.setHeader('Content-Type', `${OPENAPI_MEDIA_TYPE}; charset=utf-8`);
      res.end(JSON.stringify(apiDoc));
    })
    .all(notAllowed('GET'));

  router.route('/conformance')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      send(res, 200, { conformsTo: CONFORMANCE, links: [link(`${base(req)}/conformance`, 'self', 'conformance')] });
    })
    .all(notAllowed('GET'));

  router.route('/processes')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const b = base(req);
      const processes = catalog.list().map((p) => {
        const { inputs: _i, outputs: _o, ...summary } = catalog.describe(p);
        return {
          ...summary,
          links: [
            link(`${b}/processes/${p.id}`, 'self', 'process description'),
            link(`${b}/processes/${p.id}/execution`, REL.execute, 'execute the process'),
          ],
        };
      });
      send(res, 200, { processes, links: [link(`${b}/processes`, 'self', 'processes'), link(`${b}/jobs`, REL.jobList, 'jobs')] });
    })
    .all(notAllowed('GET'));

  router.route('/processes/:processId')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const p = processOf(req);
      const b = base(req);
      send(res, 200, {
        ...catalog.describe(p),
        links: [
          link(`${b}/processes/${p.id}`, 'self', 'process description'),
          link(`${b}/processes/${p.id}/execution`, REL.execute, 'execute the process'),
          link(`${b}/jobs?processID=${p.id}`, REL.jobList, 'jobs of this process'),
        ],
      });
    })
    .all(notAllowed('GET'));

  // ---- execution ----
  const requireJson = (req: Request, _res: Response, next: NextFunction): void => {
    if (hasBody(req) && !req.is(['application/json', 'application/*+json'])) {
      return next(new OgcException(415, 'unsupported-media-type', 'the execution request must be JSON (Content-Type: application/json)'));
    }
    next();
  };

  router.route('/processes/:processId/execution')
    .post(requireJson, json, async (req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      if (opts.access && !opts.access.user(req)) throw new OgcException(401, 'unauthorized', 'log in (session cookie or Authorization: Bearer <API token>) to execute processes');
      const p = processOf(req);
      const body = parse(ExecuteBody, req.body ?? {}, 'invalid-body');
      const desc = catalog.describe(p);
      const issues: ExceptionIssue[] = [];
      const given = unwrapInputs(body.inputs, issues);
      for (const k of Object.keys(given)) {
        if (!desc.inputs[k]) issues.push({ path: `inputs.${k}`, input: k, message: `process ${p.id} has no input "${k}" (inputs: ${Object.keys(desc.inputs).join(', ')})` });
      }
      for (const [k, d] of Object.entries(desc.inputs)) {
        if (d.minOccurs > 0 && !(k in body.inputs)) issues.push({ path: `inputs.${k}`, input: k, message: `input "${k}" is required (${d.description})` });
      }
      for (const k of Object.keys(body.outputs ?? {})) {
        if (!desc.outputs[k]) issues.push({ path: `outputs.${k}`, message: `process ${p.id} has no output "${k}" (outputs: ${Object.keys(desc.outputs).join(', ')})` });
      }
      const known = Object.fromEntries(Object.entries(given).filter(([k]) => desc.inputs[k]));
      const checked = checkPathInputs(known, catalog.fileInputs(p), policyFor(req));
      issues.push(...checked.issues);
      if (issues.length) throw new OgcException(400, 'invalid-input', issueText(issues), { issues });
      let plan: unknown;
      let job: JobRecord;
      try {
        plan = catalog.planWith(p, checked.inputs);
        opts.access?.authorizePlan(req, plan);
        const owner = opts.access?.user(req)?.id ?? opts.owner?.(req) ?? null;
        job = submitWithinQuota(req, plan, () => jobs.submit(plan, { processId: p.id, inputs: checked.inputs, owner }));
      } catch (e) {
        if (e instanceof PlanError) {
          const list = planIssues(e, desc);
          throw new OgcException(400, 'invalid-input', issueText(list), { issues: list });
        }
        throw e;
      }
      const accepted = (reason: 'requested' | 'large-input' | 'timeout') => {
        let j = job;
        try { j = jobs.get(job.id) ?? job; } catch { /* closing: the database is gone, answer with what we have */ }
        send(res, 201, { ...statusInfo(req, j), 'vantage:async': reason }, {
          Location: `${base(req)}/jobs/${job.id}`,
          'Preference-Applied': 'respond-async',
        });
      };
      if (prefersAsync(req)) return accepted('requested');
      if (syncLimitPoints < Infinity && (await catalog.inputPoints(plan)) > syncLimitPoints) return accepted('large-input');
      const done = await waitFor(job.id, syncTimeoutMs);
      if (!done) return accepted('timeout');
      if (done.state === 'successful') return send(res, 200, results(req, done), { 'Content-Location': `${base(req)}/jobs/${done.id}/results` });
      if (done.state === 'dismissed') throw new OgcException(500, 'job-dismissed', `job ${done.id} was dismissed before it finished`, { jobID: done.id });
      throw new OgcException(500, 'job-failed', failure(req, done), { jobID: done.id });
    })
    .all(notAllowed('POST'));

  // ---- jobs ----
  router.route('/jobs')
    .get((req, res) => {
      const q = parse(JobListQuery, req.query, 'invalid-parameter-value');
      const rows = jobs.list({ limit: q.limit + 1, offset: q.offset, processId: q.processID, states: q.status ? STATES_OF[q.status] : undefined, ...jobScope(req) });
      const page = rows.slice(0, q.limit);
      const b = base(req);
      const qs = (offset: number) => {
        const s = new URLSearchParams();
        s.set('limit', String(q.limit));
        s.set('offset', String(offset));
        if (q.processID) s.set('processID', q.processID);
        if (q.status) s.set('status', q.status);
        return `${b}/jobs?${s}`;
      };
      const links = [link(qs(q.offset), 'self', 'this page')];
      if (rows.length > q.limit) links.push(link(qs(q.offset + q.limit), 'next', 'next page'));
      if (q.offset > 0) links.push(link(qs(Math.max(0, q.offset - q.limit)), 'prev', 'previous page'));
      send(res, 200, { jobs: page.map((j) => statusInfo(req, j)), numberReturned: page.length, links });
    })
    .all(notAllowed('GET'));

  router.route('/jobs/:jobId')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      send(res, 200, statusInfo(req, jobOf(req)));
    })
    .delete(async (req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const j = jobOf(req);
      let r = jobs.dismiss(j.id) ?? j;
      if (!FINAL_STATES.includes(r.state)) r = (await waitFor(j.id, dismissWaitMs)) ?? jobs.get(j.id) ?? r;
      // It may have finished on its own in the meantime: a finished job is dismissed at once.
      if (r.state !== 'dismissed' && FINAL_STATES.includes(r.state)) r = jobs.dismiss(j.id) ?? r;
      const info = statusInfo(req, r);
      send(res, 200, { ...info, status: 'dismissed', message: r.state === 'dismissed' ? r.message : 'dismissing' });
    })
    .all(notAllowed('GET, DELETE'));

  router.route('/jobs/:jobId/results')
    .get((req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const j = jobOf(req);
      if (j.state === 'successful') return send(res, 200, results(req, j));
      if (j.state === 'failed') throw new OgcException(500, 'job-failed', failure(req, j), { jobID: j.id });
      if (j.state === 'dismissed') throw new OgcException(404, 'no-such-job', `job ${j.id} was dismissed; it has no results`, { jobID: j.id });
      throw new OgcException(404, 'result-not-ready', `job ${j.id} is ${j.state === 'paused' ? 'paused' : j.state} (${Math.round(j.progress)} %); its results are not ready`, { jobID: j.id });
    })
    .all(notAllowed('GET'));

  for (const action of ['pause', 'resume'] as const) {
    router.route(`/jobs/:jobId/${action}`)
      .post((req, res) => {
        parse(FormatQuery, req.query, 'invalid-parameter-value');
        const j = jobOf(req);
        if (FINAL_STATES.includes(j.state)) throw new OgcException(409, 'job-not-controllable', `job ${j.id} is ${j.state}; only accepted, running or paused jobs can be ${action}d`, { jobID: j.id });
        const r = (action === 'pause' ? jobs.pause(j.id) : jobs.resume(j.id)) ?? j;
        send(res, 200, statusInfo(req, r));
      })
      .all(notAllowed('POST'));
  }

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
      closed = true;
      for (const c of [...waiting]) c();
    },
  });
}
