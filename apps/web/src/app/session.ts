/**
 * The app's API client and who is signed in. Every call goes through `api()`: JSON in and out, the session
 * cookie (same origin, sent by the browser), the CSRF token on state-changing requests (the server refuses a
 * cookie session's POST/PUT/PATCH/DELETE without it) and the share-link header when the tab was opened on a
 * share link. Errors of both APIs become one `ApiError`: the collaborative/tile API's `{ error: { code,
 * message } }` and OGC API – Processes' problem+json `{ type, title, detail }`.
 */
import { auth, authHeaders } from '../api.ts';

export interface User { id: string; username: string; displayName: string; role: 'user' | 'admin' }

export class ApiError extends Error {
  constructor(readonly status: number, readonly code: string, message: string, readonly body: unknown) {
    super(message);
    this.name = 'ApiError';
  }
}

const UNSAFE = new Set(['POST', 'PUT', 'PATCH', 'DELETE']);

type Listener = (user: User | null) => void;
const listeners = new Set<Listener>();

export const session = {
  user: null as User | null,
  /** The session's CSRF token (from the login answer or GET /api/auth/me); null when signed out. */
  csrf: null as string | null,
  /** Whether GET /api/auth/me has answered once. */
  known: false,
};

export function onSessionChange(cb: Listener): () => void {
  listeners.add(cb);
  return () => listeners.delete(cb);
}

function setSession(user: User | null, csrf: string | null): void {
  const changed = session.user?.id !== user?.id || session.user?.role !== user?.role;
  session.user = user;
  session.csrf = csrf;
  session.known = true;
  // The viewer's own requests (opening a share link joins the workspace: a POST) need the token too.
  auth.csrf = csrf;
  if (changed) for (const l of listeners) l(user);
}

/** Headers every state-changing request of this tab needs (tus uploads use them as well). */
export function requestHeaders(): Record<string, string> {
  return { ...authHeaders(), ...(session.csrf ? { 'X-CSRF-Token': session.csrf } : {}) };
}

function errorOf(status: number, body: unknown, fallback: string): ApiError {
  const b = body as { error?: { code?: string; message?: string }; type?: string; title?: string; detail?: string } | null;
  if (b?.error?.message) return new ApiError(status, b.error.code ?? 'error', b.error.message, body);
  if (b?.type || b?.detail) {
    // OGC problem types end in their name: …/ogcapi-processes-1/1.0/no-such-process.
    const code = String(b.type ?? '').split('/').pop() || 'error';
    return new ApiError(status, code, String(b.detail ?? b.title ?? fallback), body);
  }
  return new ApiError(status, status === 0 ? 'network' : 'http', fallback, body);
}

export type ApiInit = Omit<RequestInit, 'body'> & { body?: BodyInit | Record<string, unknown> | unknown[] | null };

/**
 * fetch as JSON: a plain object or array body is sent as JSON; answers with no body give null. A refused CSRF
 * token (the session was renewed in another tab) is fetched again once and the request repeated.
 */
export async function api<T = unknown>(path: string, init: ApiInit = {}, retried = false): Promise<T> {
  const method = (init.method ?? 'GET').toUpperCase();
  const headers: Record<string, string> = { Accept: 'application/json', ...authHeaders(), ...(init.headers as Record<string, string> | undefined) };
  if (UNSAFE.has(method) && session.csrf) headers['X-CSRF-Token'] = session.csrf;
  let body = init.body as BodyInit | null | undefined;
  const raw = init.body as unknown;
  if (raw !== null && raw !== undefined && typeof raw === 'object' && !(raw instanceof Blob) && !(raw instanceof FormData) && !(raw instanceof ArrayBuffer) && !ArrayBuffer.isView(raw) && !(raw instanceof URLSearchParams) && !(raw instanceof ReadableStream)) {
    body = JSON.stringify(raw);
    headers['Content-Type'] ??= 'application/json';
  } else if (typeof raw === 'string') headers['Content-Type'] ??= 'application/json';
  let res: Response;
  try {
    res = await fetch(path, { ...init, method, headers, body, credentials: 'same-origin' });
  } catch (e) {
    throw new ApiError(0, 'network', `The server could not be reached (${(e as Error).message})`, null);
  }
  const text = await res.text();
  let parsed: unknown = null;
  if (text) { try { parsed = JSON.parse(text); } catch { parsed = text; } }
  if (!res.ok) {
    const err = errorOf(res.status, parsed, `${method} ${path}: HTTP ${res.status}`);
    if (res.status === 403 && err.code === 'csrf' && !retried) {
      await refreshSession();
      return api<T>(path, init, true);
    }
    if (res.status === 401 && session.user && path !== '/api/auth/login') setSession(null, null);
    throw err;
  }
  return parsed as T;
}

/** Who am I (and the CSRF token): at start, and after a refused token. */
export async function refreshSession(): Promise<User | null> {
  try {
    const me = await api<{ user: User | null; csrfToken: string | null }>('/api/auth/me', {}, true);
    setSession(me.user, me.csrfToken);
  } catch {
    setSession(null, null);
  }
  return session.user;
}

export async function signIn(username: string, password: string): Promise<User> {
  const r = await api<{ user: User; csrfToken: string }>('/api/auth/login', { method: 'POST', body: { username, password } }, true);
  setSession(r.user, r.csrfToken);
  return r.user;
}

export async function signOut(): Promise<void> {
  try { await api('/api/auth/logout', { method: 'POST' }); } finally { setSession(null, null); }
}

export const isAdmin = (): boolean => session.user?.role === 'admin';
