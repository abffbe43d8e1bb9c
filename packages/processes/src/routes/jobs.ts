/** Jobs: the caller's job list (paged, by process and status), a job's status, its results, dismiss, pause and resume. */
import type { Router } from 'express';
import { FINAL_STATES, type JobState } from '@vantage/pipeline';
import type { OgcStatus, OgcContext } from '../context.ts';
import { OgcException } from '../errors.ts';
import { FormatQuery, JobListQuery } from '../schemas.ts';

const STATES_OF: Record<OgcStatus, JobState[]> = {
  accepted: ['accepted'], running: ['running', 'paused'], successful: ['successful'], failed: ['failed'], dismissed: ['dismissed'],
};

export function jobRoutes(router: Router, c: OgcContext): void {
  const { jobs, dismissWaitMs, parse, send, link, base, statusInfo, results, failure, jobOf, jobScope, waitFor, notAllowed } = c;
  router.route('/jobs')
    .get(async (req, res) => {
      const q = parse(JobListQuery, req.query, 'invalid-parameter-value');
      const rows = await jobs.list({ limit: q.limit + 1, offset: q.offset, processId: q.processID, states: q.status ? STATES_OF[q.status] : undefined, ...jobScope(req) });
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
    .get(async (req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      send(res, 200, statusInfo(req, await jobOf(req)));
    })
    .delete(async (req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const j = await jobOf(req);
      let r = (await jobs.dismiss(j.id)) ?? j;
      if (!FINAL_STATES.includes(r.state)) r = (await waitFor(j.id, dismissWaitMs)) ?? (await jobs.get(j.id)) ?? r;
      // It may have finished on its own in the meantime: a finished job is dismissed at once.
      if (r.state !== 'dismissed' && FINAL_STATES.includes(r.state)) r = (await jobs.dismiss(j.id)) ?? r;
      const info = statusInfo(req, r);
      send(res, 200, { ...info, status: 'dismissed', message: r.state === 'dismissed' ? r.message : 'dismissing' });
    })
    .all(notAllowed('GET, DELETE'));

  router.route('/jobs/:jobId/results')
    .get(async (req, res) => {
      parse(FormatQuery, req.query, 'invalid-parameter-value');
      const j = await jobOf(req);
      if (j.state === 'successful') return send(res, 200, results(req, j));
      if (j.state === 'failed') throw new OgcException(500, 'job-failed', failure(req, j), { jobID: j.id });
      if (j.state === 'dismissed') throw new OgcException(404, 'no-such-job', `job ${j.id} was dismissed; it has no results`, { jobID: j.id });
      throw new OgcException(404, 'result-not-ready', `job ${j.id} is ${j.state === 'paused' ? 'paused' : j.state} (${Math.round(j.progress)} %); its results are not ready`, { jobID: j.id });
    })
    .all(notAllowed('GET'));

  for (const action of ['pause', 'resume'] as const) {
    router.route(`/jobs/:jobId/${action}`)
      .post(async (req, res) => {
        parse(FormatQuery, req.query, 'invalid-parameter-value');
        const j = await jobOf(req);
        if (FINAL_STATES.includes(j.state)) throw new OgcException(409, 'job-not-controllable', `job ${j.id} is ${j.state}; only accepted, running or paused jobs can be ${action}d`, { jobID: j.id });
        const r = (await (action === 'pause' ? jobs.pause(j.id) : jobs.resume(j.id))) ?? j;
        send(res, 200, statusInfo(req, r));
      })
      .all(notAllowed('POST'));
  }
}
