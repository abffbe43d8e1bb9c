/**
 * Small HTTP helpers: security headers, JSON bodies, content-coding negotiation, ETag matching and 304s, a
 * byte-bounded LRU. (JSON errors: HttpError and sendHttpError of @vantage/access, shared by every JSON API.)
 */
import type { IncomingMessage, ServerResponse } from 'node:http';

/**
 * CSP: scripts and styles only from this origin; workers may also come from blob: URLs; WebAssembly
 * compilation is allowed ('wasm-unsafe-eval', the kernels). Images and fetches may also go to other http(s)
 * servers: the context layers users add to a workspace (WMS / WMTS / XYZ imagery, GeoJSON / KML, 3D Tiles
 * by URL, issue 15) are read by the browser from their own servers. Scripts stay 'self' only, so what such a
 * server answers is only ever data.
 */
export const CSP = [
  "default-src 'self'",
  "script-src 'self' 'wasm-unsafe-eval'",
  "worker-src 'self' blob:",
  "img-src 'self' data: blob: https: http:",
  "style-src 'self' 'unsafe-inline'",
  "connect-src 'self' https: http:",
  "object-src 'none'",
  "base-uri 'self'",
  "frame-ancestors 'none'",
].join('; ');

/** The headers of every response of the server (set first, so error paths keep them too). */
export const SECURITY_HEADERS: Readonly<Record<string, string>> = {
  'X-Content-Type-Options': 'nosniff',
  'X-Frame-Options': 'DENY',
  'Content-Security-Policy': CSP,
  'Referrer-Policy': 'no-referrer',
};

export function setSecurityHeaders(res: ServerResponse): void {
  for (const [k, v] of Object.entries(SECURITY_HEADERS)) res.setHeader(k, v);
}

/** JSON body with explicit cache headers (no express ETag: we set our own where it matters). */
export function sendJson(res: ServerResponse, body: string | Buffer, headers: Record<string, string>): void {
  res.statusCode = 200;
  res.setHeader('Content-Type', 'application/json; charset=utf-8');
  for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
  res.setHeader('Content-Length', Buffer.byteLength(body));
  res.end(body);
}

export type Coding = 'br' | 'gzip' | 'identity';

/**
 * Picks the payload coding from Accept-Encoding: br whenever the client accepts it (the stored bytes),
 * else gzip, else identity. No header means identity (the safe reading for non-browser clients).
 * q-values are honoured (`br;q=0` refuses br); `*` stands for codings not listed.
 */
export function chooseCoding(header: string | undefined): Coding {
  if (!header) return 'identity';
  const q = new Map<string, number>();
  for (const part of header.split(',')) {
    const [name, ...params] = part.trim().toLowerCase().split(';');
    if (!name) continue;
    let weight = 1;
    for (const p of params) {
      const m = /^\s*q\s*=\s*([0-9.]+)\s*$/.exec(p);
      if (m) weight = Number(m[1]);
    }
    if (!Number.isFinite(weight)) weight = 0;
    q.set(name.trim(), weight);
  }
  const accepts = (c: string): boolean => (q.get(c) ?? q.get('*') ?? 0) > 0;
  if (accepts('br')) return 'br';
  if (accepts('gzip') || accepts('x-gzip')) return 'gzip';
  return 'identity';
}

/** If-None-Match against one strong ETag (weak comparison, as RFC 9110 asks for GET). */
export function etagMatches(header: string | undefined, etag: string): boolean {
  if (!header) return false;
  if (header.trim() === '*') return true;
  const bare = etag.replace(/^W\//, '');
  return header.split(',').some((t) => t.trim().replace(/^W\//, '') === bare);
}

/** Headers of an immutable, encoding-negotiated payload; answers 304 (and returns true) when the client has it. */
export function cachedImmutable(req: IncomingMessage, res: ServerResponse, etag: string, cacheControl: string): boolean {
  res.setHeader('ETag', etag);
  res.setHeader('Cache-Control', cacheControl);
  res.setHeader('Vary', 'Accept-Encoding');
  if (!etagMatches(req.headers['if-none-match'], etag)) return false;
  res.statusCode = 304;
  res.end();
  return true;
}

export function notModified(res: ServerResponse, headers: Record<string, string>): void {
  for (const [k, v] of Object.entries(headers)) res.setHeader(k, v);
  res.statusCode = 304;
  res.end();
}

/** Least-recently-used cache bounded by total bytes (and by entry size: big entries are not kept). */
export class ByteLru<V extends { length: number }> {
  private map = new Map<string, V>();
  private bytes = 0;

  constructor(private readonly maxBytes: number, private readonly maxEntryBytes = maxBytes / 8) {}

  get(key: string): V | undefined {
    const v = this.map.get(key);
    if (v !== undefined) {
      this.map.delete(key);
      this.map.set(key, v);
    }
    return v;
  }

  set(key: string, v: V): void {
    if (v.length > this.maxEntryBytes) return;
    const old = this.map.get(key);
    if (old !== undefined) {
      this.bytes -= old.length;
      this.map.delete(key);
    }
    this.map.set(key, v);
    this.bytes += v.length;
    while (this.bytes > this.maxBytes) {
      const first = this.map.keys().next();
      if (first.done) break;
      this.bytes -= this.map.get(first.value)!.length;
      this.map.delete(first.value);
    }
  }

  /** Drops every entry whose key starts with `prefix` (a retired dataset version). */
  dropPrefix(prefix: string): void {
    for (const [k, v] of this.map) {
      if (k.startsWith(prefix)) {
        this.bytes -= v.length;
        this.map.delete(k);
      }
    }
  }

  get size(): number {
    return this.bytes;
  }
}
