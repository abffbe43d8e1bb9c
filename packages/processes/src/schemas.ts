/**
 * What the OGC endpoints accept, as zod schemas: the router validates with them and the OpenAPI document
 * (openapi.ts) is generated from them, so the two cannot drift apart.
 */
import { z } from 'zod';
import { PROCESS_ID_RE } from './catalog.ts';

export const UUID_RE = /^[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}$/i;
/** "node.option": a node id, a dot, an option name. */
export const INPUT_NAME_RE = /^[A-Za-z_][A-Za-z0-9_-]{0,63}\.[A-Za-z_][A-Za-z0-9_]{0,63}$/;

export const OGC_STATUSES = ['accepted', 'running', 'successful', 'failed', 'dismissed'] as const;

export const uint = (name: string, min: number, max: number) =>
  z.string().regex(/^\d{1,10}$/, `${name} must be a whole number`).transform(Number)
    .pipe(z.number().int().min(min, `${name} must be at least ${min}`).max(max, `${name} must be at most ${max}`));

export const JobListQuery = z.strictObject({
  limit: uint('limit', 1, 1000).default(20),
  offset: uint('offset', 0, 1_000_000_000).default(0),
  processID: z.string().regex(PROCESS_ID_RE, 'processID must be a process id').optional(),
  status: z.enum(OGC_STATUSES).optional(),
  type: z.literal('process').optional(),
  f: z.literal('json').optional(),
});

export const FormatQuery = z.strictObject({ f: z.literal('json').optional() });

export const OutputRequest = z.strictObject({
  transmissionMode: z.literal('value', 'only transmissionMode "value" is supported').optional(),
  format: z.looseObject({ mediaType: z.literal('application/json', 'outputs are JSON (application/json)').optional() }).optional(),
});

export const ExecuteBody = z.strictObject({
  inputs: z.record(z.string().regex(INPUT_NAME_RE, 'an input name is "node.option", e.g. "read.path"'), z.unknown())
    .refine((o) => Object.keys(o).length <= 256, 'at most 256 inputs').default({}),
  outputs: z.record(z.string().min(1).max(200), OutputRequest).optional(),
  response: z.literal('document', 'only response "document" is supported').optional(),
});

/** `/`: the landing page as JSON, or (f=html) the web viewer. */
export const LandingQuery = z.object({ f: z.enum(['json', 'html'], 'f must be "json" or "html"').optional() });

/** `/openapi`: the API definition as JSON, or (f=html) its page for people. */
export const OpenApiQuery = z.strictObject({ f: z.enum(['json', 'html'], 'f must be "json" or "html"').optional() });
