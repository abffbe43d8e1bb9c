/**
 * Execution: `POST /processes/{id}/execution` checks the inputs (names, required ones, file inputs against the
 * caller's rules), builds the plan, records the job within the caller's quotas and answers synchronously (200,
 * the results) or asynchronously (201, the job's status) — on request, for large inputs, or after a timeout.
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { PlanError, type JobRecord, type PlanIssue } from '@vantage/pipeline';
import type { ProcessDescription } from '../catalog.ts';
import { issueText, type OgcContext } from '../context.ts';
import { OgcException, type ExceptionIssue } from '../errors.ts';
import { DEFAULT_BODY_LIMIT } from '../options.ts';
import { checkPathInputs } from '../paths.ts';
import { ExecuteBody, FormatQuery } from '../schemas.ts';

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

function hasBody(req: Request): boolean {
  const len = req.headers['content-length'];
  return req.headers['transfer-encoding'] !== undefined || (len !== undefined && len !== '0');
}

export function executionRoutes(router: Router, c: OgcContext): void {
  const { opts, catalog, jobs, syncLimitPoints, syncTimeoutMs, parse, send, base, statusInfo, results, failure, processOf, policyFor, submitWithinQuota, waitFor, notAllowed } = c;
  const json = express.json({ limit: opts.bodyLimit ?? DEFAULT_BODY_LIMIT, strict: true, type: () => true });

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
        await opts.access?.authorizePlan(req, plan);
        const owner = opts.access?.user(req)?.id ?? opts.owner?.(req) ?? null;
        job = await submitWithinQuota(req, plan, (maxActive) => jobs.submit(plan, { processId: p.id, inputs: checked.inputs, owner, maxActive }));
      } catch (e) {
        if (e instanceof PlanError) {
          const list = planIssues(e, desc);
          throw new OgcException(400, 'invalid-input', issueText(list), { issues: list });
        }
        throw e;
      }
      const accepted = async (reason: 'requested' | 'large-input' | 'timeout') => {
        let j = job;
        try { j = (await jobs.get(job.id)) ?? job; } catch { /* closing: the database is gone, answer with what we have */ }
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
}
