/** Share links: made and revoked by a workspace's owner, opened by anyone holding one. */
import { z } from 'zod';
import { HttpError } from '../errors.ts';
import type { Principal } from '../principal.ts';
import { route, type AnyRoute } from '../routes.ts';
import { Id } from '../schemas.ts';
import { Err, Ok, Workspace, WsParams, type ApiDeps } from './shared.ts';

const LinkOut = z.object({ id: z.string(), workspaceId: z.string(), scope: z.enum(['view', 'edit']), created: z.string(), createdBy: z.string(), expires: z.number().nullable(), revoked: z.boolean() });

export function linkRoutes(d: ApiDeps): AnyRoute[] {
  const { ws, changed, credentialsEnded } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/links', summary: 'Share links of a workspace (owner; without their tokens)', tags: ['sharing'], auth: 'user',
      params: WsParams, responses: { 200: { description: 'links', schema: z.object({ links: z.array(LinkOut) }) } },
      handler: async ({ principal, params }) => ({ links: await ws.links(principal, params.id) }),
    }),
    route({
      method: 'post', path: '/api/workspaces/:id/links', summary: 'Create a share link: view shows the workspace, edit joins it; optional expiry', tags: ['sharing'], auth: 'user',
      params: WsParams, body: z.object({ scope: z.enum(['view', 'edit']), expiresInDays: z.number().int().min(1).max(3650).optional() }).strict(),
      responses: { 201: { description: 'the link; its token is shown only now', schema: LinkOut.extend({ token: z.string(), url: z.string() }) } },
      async handler({ principal, params, body, status }) {
        status(201);
        const l = await ws.createLink(principal, params.id, body.scope, body.expiresInDays);
        return { ...l, url: `/#share=${l.token}` };
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/links/:link', summary: 'Revoke a share link (owner); members who joined through it lose the membership', tags: ['sharing'], auth: 'user',
      params: z.object({ id: Id, link: Id }).strict(), responses: { 200: { description: 'revoked', schema: Ok } },
      async handler({ principal, params }) {
        await ws.revokeLink(principal, params.id, params.link);
        await changed();
        await credentialsEnded();
        return { ok: true as const };
      },
    }),
    route({
      method: 'post', path: '/api/share/open', summary: 'Open a share link: the workspace it shows; an edit link also makes a logged-in user a member', tags: ['sharing'], auth: 'public',
      body: z.object({ token: z.string().max(200) }).strict(),
      responses: { 200: { description: 'the workspace and the link\'s scope', schema: z.object({ workspace: Workspace, scope: z.enum(['view', 'edit']), joined: z.boolean() }) }, 404: Err('unknown, expired or revoked link') },
      async handler({ principal, body }) {
        const l = await ws.resolveLink(body.token);
        if (!l) throw new HttpError(404, 'not_found', 'this link is unknown, expired or revoked');
        const joined = principal.user ? await ws.join(principal.user.id, l) : false;
        if (joined) await changed();
        const p: Principal = { ...principal, link: { id: l.id, workspaceId: l.workspaceId, scope: l.scope, createdBy: l.createdBy } };
        return { workspace: (await ws.require(p, l.workspaceId, 'view')).ws, scope: l.scope, joined };
      },
    }),
  ];
}
