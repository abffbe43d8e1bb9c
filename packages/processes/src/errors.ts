/**
 * OGC API - Processes exceptions (RFC 7807 problem details): `{ type, title, status, detail }`, sent as
 * application/problem+json. Messages are written for clients: no stack traces, SQL or server paths.
 */
import type { Response } from 'express';

export const EXCEPTION_BASE = 'http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/';

/**
 * Exception names: the first four are OGC API - Processes 1.0's own; the others follow the same pattern
 * for the HTTP errors the standard leaves open.
 */
export type ExceptionName =
  | 'no-such-process'
  | 'no-such-job'
  | 'result-not-ready'
  | 'invalid-parameter-value'
  | 'invalid-input'
  | 'invalid-body'
  | 'payload-too-large'
  | 'disk-quota-exceeded'
  | 'too-many-jobs'
  | 'unsupported-media-type'
  | 'method-not-allowed'
  | 'not-found'
  | 'job-not-controllable'
  | 'job-failed'
  | 'job-dismissed'
  | 'unavailable'
  | 'unauthorized'
  | 'forbidden'
  | 'internal-error';

const TITLES: Record<ExceptionName, string> = {
  unauthorized: 'Not logged in',
  forbidden: 'Not allowed',
  'no-such-process': 'No such process',
  'no-such-job': 'No such job',
  'result-not-ready': 'Result not ready',
  'invalid-parameter-value': 'Invalid parameter value',
  'invalid-input': 'Invalid execution inputs',
  'invalid-body': 'Invalid request body',
  'payload-too-large': 'Request body too large',
  'disk-quota-exceeded': 'Disk quota exceeded',
  'too-many-jobs': 'Too many jobs',
  'unsupported-media-type': 'Unsupported media type',
  'method-not-allowed': 'Method not allowed',
  'not-found': 'Not found',
  'job-not-controllable': 'The job cannot be controlled in its current state',
  'job-failed': 'The job failed',
  'job-dismissed': 'The job was dismissed',
  'unavailable': 'Service unavailable',
  'internal-error': 'Internal server error',
};

export interface ExceptionIssue {
  /** Where: an input name ("read.path"), a body field ("inputs") or a plan path ("nodes.x.options.k"). */
  path: string;
  message: string;
  /** The execution input the issue is about, when it maps to one. */
  input?: string;
}

export class OgcException extends Error {
  constructor(
    readonly status: number,
    readonly kind: ExceptionName,
    readonly detail: string,
    readonly extra: { issues?: ExceptionIssue[]; jobID?: string; [k: string]: unknown } = {},
  ) {
    super(detail);
    this.name = 'OgcException';
  }

  body(): Record<string, unknown> {
    return { type: EXCEPTION_BASE + this.kind, title: TITLES[this.kind], status: this.status, detail: this.detail, ...this.extra };
  }
}

export function sendException(res: Response, e: OgcException, headers: Record<string, string> = {}): void {
  if (res.headersSent) {
    res.destroy();
    return;
  }
  const body = JSON.stringify(e.body());
  res.status(e.status);
  res.setHeader('Content-Type', 'application/problem+json; charset=utf-8');
  res.setHeader('Cache-Control', 'no-store');
  for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
  res.end(body);
}

/** Job messages come from node errors: keep the first lines, never a stack trace. */
export function clientMessage(message: string): string {
  const lines = message.split('\n').filter((l) => !/^\s+at\s/.test(l));
  const text = lines.join('\n').trim();
  return text.length > 2000 ? `${text.slice(0, 2000)}…` : text || 'unknown error';
}
