/**
 * The OGC API's own definition (the landing page's `service-desc`): an OpenAPI 3.0 document — the version
 * OGC API - Common's "OpenAPI 3.0" conformance class and OGC clients such as OWSLib look for — of the
 * landing page, conformance, processes and jobs, with parameters and bodies generated from the zod schemas
 * the router validates with, and a plain HTML page of it (`service-doc`).
 */
import { z } from 'zod';
import { EXCEPTION_BASE } from './errors.ts';
import { ExecuteBody, JobListQuery, OpenApiQuery, FormatQuery, LandingQuery } from './schemas.ts';

export const OPENAPI_MEDIA_TYPE = 'application/vnd.oai.openapi+json;version=3.0';

const schema = (s: z.ZodType): Record<string, unknown> => {
  const j = z.toJSONSchema(s, { io: 'input', unrepresentable: 'any', target: 'openapi-3.0' }) as Record<string, unknown>;
  delete j.$schema;
  return j;
};

function queryParameters(s: z.ZodType): unknown[] {
  const js = schema(s) as { properties?: Record<string, Record<string, unknown>>; required?: string[] };
  return Object.entries(js.properties ?? {}).map(([name, ps]) => ({ name, in: 'query', required: false, schema: ps }));
}

const pathParameter = (name: string, description: string, pattern: string) =>
  ({ name, in: 'path', required: true, description, schema: { type: 'string', pattern } });

const json = (description: string, ref?: string) => ({
  description,
  content: { 'application/json': { schema: ref ? { $ref: `#/components/schemas/${ref}` } : { type: 'object' } } },
});
const problem = (description: string) => ({
  description, content: { 'application/problem+json': { schema: { $ref: '#/components/schemas/Exception' } } },
});

interface Op { summary: string; tags: string[]; parameters?: unknown[]; requestBody?: unknown; responses: Record<string, unknown>; security?: unknown[] }

/** The document; `links` of the landing page are root-relative, so is `servers` (the API's own origin). */
export function openapiDocument(info: { title: string; description: string }): Record<string, unknown> {
  const processId = pathParameter('processId', 'a process id', '^[a-z0-9][a-z0-9_-]{0,63}$');
  const jobId = pathParameter('jobId', 'a job id (UUID)', '^[0-9a-fA-F-]{36}$');
  const fmt = queryParameters(FormatQuery);
  const user = [{ token: [] }, { session: [] }];
  const jobNotFound = problem('no such job, or not one of the caller\'s');
  const get = (summary: string, tags: string[], responses: Record<string, unknown>, parameters: unknown[] = fmt): { get: Op } =>
    ({ get: { summary, tags, parameters, responses } });
  const control = (action: string): { post: Op } => ({
    post: {
      summary: `${action} a running job (Vantage, not OGC)`, tags: ['jobs'], parameters: [jobId, ...fmt], security: user,
      responses: { 200: json('the job\'s status', 'StatusInfo'), 404: jobNotFound, 409: problem('the job has finished') },
    },
  });
  const paths: Record<string, Record<string, Op>> = {
    '/': get('Landing page: links to the API definition, conformance, processes and jobs', ['capabilities'],
      { 200: json('the landing page (f=html: the web viewer)', 'LandingPage'), 400: problem('bad f') }, queryParameters(LandingQuery)),
    '/openapi': get('This document (f=html: a page for people)', ['capabilities'], { 200: { description: 'OpenAPI 3.0', content: { [OPENAPI_MEDIA_TYPE]: { schema: { type: 'object' } } } } }, queryParameters(OpenApiQuery)),
    '/conformance': get('Conformance classes the API implements', ['capabilities'], { 200: json('conformance declaration', 'Conformance') }),
    '/processes': get('The processes (saved pipeline plans)', ['processes'], { 200: json('process summaries with links', 'ProcessList') }),
    '/processes/{processId}': get('A process description: inputs "node.option" with JSON schemas, outputs', ['processes'],
      { 200: json('the process description'), 404: problem('no such process') }, [processId, ...fmt]),
    '/processes/{processId}/execution': {
      post: {
        summary: 'Execute a process: synchronously (200, results) or, with Prefer: respond-async, for large inputs or long runs, as a job (201)',
        tags: ['processes'], security: user,
        parameters: [processId, ...fmt, { name: 'Prefer', in: 'header', required: false, schema: { type: 'string', example: 'respond-async' } }],
        requestBody: { required: true, content: { 'application/json': { schema: schema(ExecuteBody) } } },
        responses: {
          200: json('the results (synchronous)', 'Results'),
          201: { ...json('the job\'s status (asynchronous); Location: /jobs/{jobId}', 'StatusInfo'), headers: { Location: { schema: { type: 'string' } } } },
          400: problem('invalid inputs (every problem listed in "issues")'),
          401: problem('not logged in'),
          403: problem('not allowed (e.g. storing a layer into a dataset without edit rights)'),
          404: problem('no such process'),
          413: problem('request body too large, or the caller\'s folder is over its disk quota'),
          415: problem('the body is not JSON'),
          429: problem('the caller already runs as many jobs as allowed'),
          500: problem('the job failed (synchronous)'),
        },
      },
    },
    '/jobs': get('The caller\'s jobs (administrators: all), newest first, paged', ['jobs'],
      { 200: json('job list', 'JobList'), 400: problem('invalid parameter') }, queryParameters(JobListQuery)),
    '/jobs/{jobId}': {
      get: { summary: 'A job\'s status', tags: ['jobs'], parameters: [jobId, ...fmt], responses: { 200: json('status', 'StatusInfo'), 404: jobNotFound } },
      delete: { summary: 'Dismiss a job: stop it (its outputs are discarded) or mark a finished one dismissed', tags: ['jobs'], parameters: [jobId, ...fmt], responses: { 200: json('status', 'StatusInfo'), 404: jobNotFound } },
    },
    '/jobs/{jobId}/results': get('A successful job\'s results', ['jobs'],
      { 200: json('the results', 'Results'), 404: problem('no such job, or results not ready'), 500: problem('the job failed') }, [jobId, ...fmt]),
    '/jobs/{jobId}/pause': control('Pause'),
    '/jobs/{jobId}/resume': control('Resume'),
  };
  const link = { type: 'object', required: ['href', 'rel'], properties: { href: { type: 'string' }, rel: { type: 'string' }, type: { type: 'string' }, title: { type: 'string' } } };
  const links = { type: 'array', items: { $ref: '#/components/schemas/Link' } };
  return {
    openapi: '3.0.3',
    info: { title: info.title, description: info.description, version: '1.0.0' },
    servers: [{ url: '/' }],
    paths,
    components: {
      securitySchemes: {
        token: { type: 'http', scheme: 'bearer', description: 'API token (POST /api/tokens or `vantage token create`)' },
        session: { type: 'apiKey', in: 'cookie', name: 'vantage_session', description: 'from POST /api/auth/login (state-changing requests also need X-CSRF-Token)' },
      },
      schemas: {
        Link: link,
        LandingPage: { type: 'object', required: ['links'], properties: { title: { type: 'string' }, description: { type: 'string' }, links } },
        Conformance: { type: 'object', required: ['conformsTo'], properties: { conformsTo: { type: 'array', items: { type: 'string' } }, links } },
        ProcessList: { type: 'object', required: ['processes', 'links'], properties: { processes: { type: 'array', items: { type: 'object' } }, links } },
        StatusInfo: {
          type: 'object', required: ['jobID', 'status', 'type'],
          properties: {
            jobID: { type: 'string' }, processID: { type: 'string' }, type: { type: 'string', enum: ['process'] },
            status: { type: 'string', enum: ['accepted', 'running', 'successful', 'failed', 'dismissed'] }, message: { type: 'string' },
            progress: { type: 'integer', minimum: 0, maximum: 100 }, created: { type: 'string', format: 'date-time' },
            started: { type: 'string', format: 'date-time' }, finished: { type: 'string', format: 'date-time' }, updated: { type: 'string', format: 'date-time' }, links,
          },
        },
        JobList: { type: 'object', required: ['jobs', 'links'], properties: { jobs: { type: 'array', items: { $ref: '#/components/schemas/StatusInfo' } }, numberReturned: { type: 'integer' }, links } },
        Results: { type: 'object', required: ['outputs'], properties: { jobID: { type: 'string' }, processID: { type: 'string' }, status: { type: 'string' }, outputs: { type: 'object', additionalProperties: { type: 'object' } }, links } },
        Exception: {
          type: 'object', required: ['type'],
          properties: { type: { type: 'string', example: `${EXCEPTION_BASE}no-such-process` }, title: { type: 'string' }, status: { type: 'integer' }, detail: { type: 'string' }, issues: { type: 'array', items: { type: 'object' } }, jobID: { type: 'string' } },
        },
      },
    },
  };
}

const escapeHtml = (s: string): string =>
  s.replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]!);

/** The document as a page for people: every operation with its summary, parameters and answers. */
export function openapiHtml(doc: Record<string, unknown>): string {
  const info = doc.info as { title: string; description: string };
  const rows: string[] = [];
  for (const [p, ops] of Object.entries(doc.paths as Record<string, Record<string, Op>>)) {
    for (const [method, op] of Object.entries(ops)) {
      const params = (op.parameters ?? []).map((x) => (x as { name: string; in: string }).name).join(', ');
      rows.push(`<tr><td><code>${method.toUpperCase()}</code></td><td><code>${escapeHtml(p)}</code></td><td>${escapeHtml(op.summary)}</td>` +
        `<td>${escapeHtml(params)}</td><td>${Object.keys(op.responses).join(', ')}</td></tr>`);
    }
  }
  return `<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>${escapeHtml(info.title)} — OGC API</title>
<style>body{font:15px system-ui,sans-serif;margin:2rem;max-width:72rem}td,th{padding:.2rem .6rem;border-bottom:1px solid #ddd;text-align:left;vertical-align:top}code{background:#f3f3f3;padding:0 .3rem}</style>
</head><body>
<h1>${escapeHtml(info.title)} — OGC API</h1>
<p>${escapeHtml(info.description)}</p>
<p>Machine-readable: <a href="/openapi?f=json">OpenAPI 3.0</a>. Execution needs a user: <code>Authorization: Bearer &lt;API token&gt;</code>.</p>
<table><tr><th>method</th><th>path</th><th>what</th><th>parameters</th><th>answers</th></tr>
${rows.join('\n')}
</table>
</body></html>
`;
}
