/** Sessions: log in (the HttpOnly session cookie and its CSRF token), log out, who am I. */
import { z } from 'zod';
import { SESSION_COOKIE, cookie } from '../cookies.ts';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { Err, Ok, User, type ApiDeps } from './shared.ts';

export function sessionRoutes(d: ApiDeps): AnyRoute[] {
  const { ac, users, credentialsEnded } = d;
  return [
    route({
      method: 'post', path: '/api/auth/login', summary: 'Log in: sets the HttpOnly session cookie, returns the CSRF token', tags: ['auth'], auth: 'public',
      body: z.object({ username: z.string().max(64), password: z.string().max(256) }).strict(),
      responses: { 200: { description: 'logged in', schema: z.object({ user: User, csrfToken: z.string() }) }, 401: Err('wrong username or password'), 429: Err('too many failed attempts') },
      async handler({ req, res, body }) {
        // Reserved before the hash: an attempt counts from the start, so parallel ones cannot pass the limit.
        const attempt = await ac.logins.reserve(body.username, req.socket.remoteAddress ?? '?');
        if (attempt.retryAfter > 0) {
          res.setHeader('Retry-After', String(attempt.retryAfter));
          throw new HttpError(429, 'rate_limited', `too many failed logins; try again in ${attempt.retryAfter} s`);
        }
        const user = await users.authenticate(body.username, body.password);
        if (!user) throw new HttpError(401, 'unauthorized', 'wrong username or password');
        await attempt.succeeded();
        const s = await users.createSession(user.id);
        ac.setSessionCookie(req, res, s.token);
        return { user, csrfToken: s.csrf };
      },
    }),
    route({
      method: 'post', path: '/api/auth/logout', summary: 'End this session', tags: ['auth'], auth: 'user',
      responses: { 200: { description: 'logged out', schema: Ok } },
      async handler({ req, res, principal }) {
        const sid = cookie(req, SESSION_COOKIE);
        if (principal.via === 'session' && sid) await users.endSession(sid);
        await credentialsEnded();
        ac.setSessionCookie(req, res, null);
        return { ok: true as const };
      },
    }),
    route({
      method: 'get', path: '/api/auth/me', summary: 'Who am I: the user (or null), the CSRF token of the session, a presented share link', tags: ['auth'], auth: 'public',
      responses: { 200: { description: 'the principal', schema: z.object({ user: User.nullable(), csrfToken: z.string().nullable(), link: z.unknown().nullable() }) } },
      handler({ principal }) {
        return { user: principal.user, csrfToken: principal.csrf ?? null, link: principal.link ? { workspaceId: principal.link.workspaceId, scope: principal.link.scope } : null };
      },
    }),
  ];
}
