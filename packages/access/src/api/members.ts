/** Members of a workspace: who may view or edit it besides its owner. */
import { z } from 'zod';
import { route, type AnyRoute } from '../routes.ts';
import { Id } from '../schemas.ts';
import { Err, Ok, WsParams, type ApiDeps } from './shared.ts';

const MemberParams = z.object({ id: Id, user: Id }).strict();

export function memberRoutes(d: ApiDeps): AnyRoute[] {
  const { ws, changed } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/members', summary: 'Members of a workspace and their level', tags: ['workspaces'], auth: 'public',
      params: WsParams, responses: { 200: { description: 'members', schema: z.object({ members: z.array(z.unknown()) }) } },
      handler: async ({ principal, params }) => ({ members: await ws.members(principal, params.id) }),
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/members/:user', summary: 'Make a user a viewer or editor of a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: MemberParams, body: z.object({ level: z.enum(['view', 'edit']) }).strict(),
      responses: { 200: { description: 'done', schema: Ok }, 404: Err('no such workspace or user') },
      async handler({ principal, params, body }) {
        await ws.setMember(principal, params.id, params.user, body.level);
        await changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/members/:user', summary: 'Remove a member (owner), or leave a workspace (the member)', tags: ['workspaces'], auth: 'user',
      params: MemberParams, responses: { 200: { description: 'done', schema: Ok } },
      async handler({ principal, params }) {
        await ws.removeMember(principal, params.id, params.user);
        await changed();
        return { ok: true as const };
      },
    }),
  ];
}
