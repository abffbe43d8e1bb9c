/** API errors: JSON `{ error: { code, message, ...extra } }` with a stable code; never a stack trace or SQL. */
export type AccessErrorCode =
  | 'bad_request' | 'unauthorized' | 'forbidden' | 'not_found' | 'conflict' | 'version_conflict'
  | 'payload_too_large' | 'unsupported_media_type' | 'rate_limited' | 'csrf' | 'internal';

export class HttpError extends Error {
  constructor(readonly status: number, readonly code: AccessErrorCode, message: string, readonly extra: Record<string, unknown> = {}) {
    super(message);
    this.name = 'HttpError';
  }
}
