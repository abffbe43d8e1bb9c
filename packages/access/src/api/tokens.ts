/** API tokens: a user's own, for scripts and the CLI (`Authorization: Bearer <token>`). */
import { z } from 'zod';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { Id, Name } from '../schemas.ts';
import { Err, Ok, type ApiDeps } from './shared.ts';

export function tokenRoutes(d: ApiDeps): AnyRoute[] {
  const { users, credentialsEnded } = d;
  return [
    route({
      method: 'get', path: '/api/tokens', summary: 'My API tokens (without their secrets)', tags: ['users'], auth: 'user',
      responses: { 200: { description: 'tokens', schema: z.object({ tokens: z.array(z.unknown()) }) } },
      handler: async ({ principal }) => ({ tokens: await users.tokens(principal.user!.id) }),
    }),
    route({
      method: 'post', path: '/api/tokens', summary: 'Create an API token (shown once) for scripts and the CLI', tags: ['users'], auth: 'user',
      body: z.object({ name: Name, expiresInDays: z.number().int().min(1).max(3650).optional() }).strict(),
      responses: { 201: { description: 'the token (Authorization: Bearer <token>)', schema: z.object({ id: z.string(), token: z.string(), name: z.string(), expires: z.number().nullable() }) } },
      async handler({ principal, body, status }) {
        status(201);
        return users.createToken(principal.user!.id, body.name, body.expiresInDays);
      },
    }),
    route({
      method: 'delete', path: '/api/tokens/:token', summary: 'Revoke one of my API tokens', tags: ['users'], auth: 'user',
      params: z.object({ token: Id }).strict(),
      responses: { 200: { description: 'revoked', schema: Ok }, 404: Err('no such token') },
      async handler({ principal, params }) {
        if (!(await users.revokeToken(principal.user!.id, params.token))) throw new HttpError(404, 'not_found', `no token ${params.token}`);
        await credentialsEnded();
        return { ok: true as const };
      },
    }),
  ];
}
