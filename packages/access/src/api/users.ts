/** Users (administrators list, create and disable them) and changing one's own password. */
import { z } from 'zod';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { Id, Name } from '../schemas.ts';
import { USERNAME_RE } from '../users.ts';
import { Err, Ok, User, type ApiDeps } from './shared.ts';

/** What any user may learn of another: no role, nothing else. */
const UserRef = z.object({ id: z.string(), username: z.string(), displayName: z.string() });

export function userRoutes(d: ApiDeps): AnyRoute[] {
  const { ac, users, credentialsEnded } = d;
  return [
    route({
      method: 'get', path: '/api/users', summary: 'All users (admins)', tags: ['users'], auth: 'admin',
      responses: { 200: { description: 'users', schema: z.object({ users: z.array(User) }) } },
      handler: async () => ({ users: await users.list() }),
    }),
    route({
      method: 'get', path: '/api/users/by-name/:username', summary: 'Find an active user by username (to grant rights or add a member): id, username, display name', tags: ['users'], auth: 'user',
      params: z.object({ username: z.string().regex(USERNAME_RE, 'a username is 2-64 letters, digits, ".", "_" or "-"') }).strict(),
      responses: { 200: { description: 'the user', schema: UserRef }, 404: Err('no active user of that name') },
      async handler({ params }) {
        const u = await users.byName(params.username);
        if (!u) throw new HttpError(404, 'not_found', `no user named ${params.username}`);
        return { id: u.id, username: u.username, displayName: u.displayName };
      },
    }),
    route({
      method: 'post', path: '/api/users', summary: 'Create a user (admins)', tags: ['users'], auth: 'admin',
      body: z.object({
        username: z.string().regex(USERNAME_RE, 'a username is 2-64 letters, digits, ".", "_" or "-"'),
        password: z.string().min(10).max(256), displayName: Name.optional(), role: z.enum(['user', 'admin']).default('user'),
      }).strict(),
      responses: { 201: { description: 'created', schema: User }, 409: Err('the username is taken') },
      async handler({ body, status }) {
        status(201);
        return users.create(body);
      },
    }),
    route({
      method: 'delete', path: '/api/users/:user', summary: 'Disable a user (admins): sessions and tokens end, what they made stays', tags: ['users'], auth: 'admin',
      params: z.object({ user: Id }).strict(),
      responses: { 200: { description: 'disabled', schema: Ok }, 404: Err('no such user') },
      async handler({ principal, params }) {
        if (!(await users.get(params.user))) throw new HttpError(404, 'not_found', `no user ${params.user}`);
        if (params.user === principal.user!.id) throw new HttpError(400, 'bad_request', 'you cannot disable yourself');
        await users.disable(params.user);
        await credentialsEnded();
        return { ok: true as const };
      },
    }),
    route({
      method: 'put', path: '/api/users/:user/role', summary: 'Make a user an administrator or a plain user (admins; not oneself)', tags: ['users'], auth: 'admin',
      params: z.object({ user: Id }).strict(), body: z.object({ role: z.enum(['user', 'admin']) }).strict(),
      responses: { 200: { description: 'the user', schema: User }, 400: Err('one\'s own role'), 404: Err('no such user') },
      async handler({ principal, params, body }) {
        if (!(await users.get(params.user))) throw new HttpError(404, 'not_found', `no user ${params.user}`);
        // Oneself: an administrator who demotes themself by mistake could leave the server without one.
        if (params.user === principal.user!.id) throw new HttpError(400, 'bad_request', 'you cannot change your own role');
        await users.setRole(params.user, body.role);
        // A former administrator's open change streams re-check what they may still see.
        await credentialsEnded();
        return (await users.get(params.user))!;
      },
    }),
    route({
      method: 'put', path: '/api/auth/password', summary: 'Change my password: my other sessions and my API tokens end (not the one making the change)', tags: ['auth'], auth: 'user',
      body: z.object({ current: z.string().max(256), password: z.string().min(10).max(256) }).strict(),
      responses: { 200: { description: 'changed', schema: Ok }, 401: Err('wrong current password') },
      async handler({ req, principal, body }) {
        if (!await users.authenticate(principal.user!.username, body.current)) throw new HttpError(401, 'unauthorized', 'the current password is wrong');
        await users.setPassword(principal.user!.id, body.password, ac.credentials(req));
        await credentialsEnded();
        return { ok: true as const };
      },
    }),
  ];
}
