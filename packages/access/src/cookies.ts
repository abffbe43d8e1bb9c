/** The session cookie's name and a parser of the Cookie header (no dependency: the fast tile path uses it). */
import type { IncomingMessage } from 'node:http';

export const SESSION_COOKIE = 'vantage_session';

/** A cookie's value from the request's Cookie header. */
export function cookie(req: IncomingMessage, name: string): string | undefined {
  const h = req.headers.cookie;
  if (!h) return undefined;
  for (const part of h.split(';')) {
    const i = part.indexOf('=');
    if (i > 0 && part.slice(0, i).trim() === name) {
      try { return decodeURIComponent(part.slice(i + 1).trim()); } catch { return undefined; } // malformed: no cookie
    }
  }
  return undefined;
}
