/**
 * API errors of every JSON API of the server (the collaborative API here, the tile API): `{ error: { code,
 * message, ...extra } }` with a stable code; never a stack trace or SQL.
 */
import type { ServerResponse } from 'node:http';

export type HttpErrorCode =
  | 'bad_request' | 'unauthorized' | 'forbidden' | 'not_found' | 'conflict' | 'version_conflict'
  | 'payload_too_large' | 'unsupported_media_type' | 'rate_limited' | 'csrf' | 'internal'
  // the tile API's: what was not found, and a client holding an older version than the current one
  | 'dataset_not_found' | 'node_not_found' | 'layer_not_found' | 'regions_not_found' | 'stale_version' | 'method_not_allowed'
  // context rasters: a product not built, a terrain tile that does not meet the DTM
  | 'raster_not_found' | 'no_data'
  // a server at its limit of concurrent exports (503, Retry-After)
  | 'busy'
  // cluster mode: the shared object storage failed under the request (503)
  | 'storage_unavailable';
/** The codes the collaborative API answers with (the name it had before the tile API shared this class). */
export type AccessErrorCode = HttpErrorCode;

export class HttpError extends Error {
  constructor(readonly status: number, readonly code: HttpErrorCode, message: string, readonly extra: Record<string, unknown> = {}) {
    super(message);
    this.name = 'HttpError';
  }
}

/**
 * Writes the error as `{ error: { code, message, ...extra } }`; errors are never cached. Plain node:http, so
 * the tile API's fast path (no express) answers with it too. A response already under way is cut instead.
 */
export function sendHttpError(res: ServerResponse, err: HttpError): void {
  if (res.headersSent) {
    res.destroy();
    return;
  }
  const body = JSON.stringify({ error: { code: err.code, message: err.message, ...err.extra } });
  res.statusCode = err.status;
  res.setHeader('Content-Type', 'application/json; charset=utf-8');
  res.setHeader('Cache-Control', 'no-store');
  res.setHeader('Content-Length', Buffer.byteLength(body));
  res.end(body);
}
