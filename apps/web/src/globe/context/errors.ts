/**
 * What failed, in a few words, from what Cesium rejects with: an HTTP status (RequestErrorEvent), a server
 * that does not answer (a RequestErrorEvent without status), a parse error (RuntimeError, SyntaxError), a
 * bad option (DeveloperError). Never a stack trace.
 */
import * as Cesium from 'cesium';

const clip = (s: string, n = 160) => (s.length > n ? `${s.slice(0, n - 1)}…` : s);

export function describeError(e: unknown): string {
  if (e instanceof Cesium.RequestErrorEvent) {
    if (e.statusCode) return `HTTP ${e.statusCode}${e.statusCode === 404 ? ': not found' : e.statusCode === 403 || e.statusCode === 401 ? ': access refused' : ''}`;
    return 'the server does not answer, or refuses this site (CORS)';
  }
  if (e instanceof SyntaxError) return `not valid JSON: ${clip(e.message, 120)}`;
  // Cesium's RuntimeError and DeveloperError are Errors.
  if (e instanceof Error) {
    const m = (e as { message?: string }).message ?? String(e);
    // Cesium's GeoJSON reader names what it did not understand ("Unsupported GeoJSON object type: Foo").
    return clip(m.split('\n')[0] || 'unknown error');
  }
  if (typeof e === 'string') return clip(e);
  return 'unknown error';
}

/** A failed imagery tile: the HTTP status when the tile was fetched as data, else that the server gave no image. */
export function tileErrorText(err: Cesium.TileProviderError): string {
  const inner = err.error as unknown;
  if (inner instanceof Cesium.RequestErrorEvent && inner.statusCode) return `HTTP ${inner.statusCode} for tile ${err.level}/${err.x}/${err.y}`;
  return `no image for tile ${err.level}/${err.x}/${err.y}: the server does not answer, or refuses this site`;
}
