/** Who is in a workspace now (camera heartbeats; `presence` events on the change stream). */
import { z } from 'zod';
import { route, type AnyRoute } from '../routes.ts';
import { Camera } from '../schemas.ts';
import type { Principal } from '../principal.ts';
import { Ok, WsParams, type ApiDeps } from './shared.ts';

const Entry = z.object({ user: z.string(), displayName: z.string(), color: z.string(), camera: Camera, seenAt: z.string() });

/**
 * Who a heartbeat is from: the user, or for a share link without a login the link (its guests share one
 * entry: they are not told apart by anything the server could trust).
 */
function who(p: Principal): { key: string; name: string } {
  if (p.user) return { key: p.user.id, name: p.user.displayName || p.user.username };
  return { key: `link-${p.link!.id}`, name: 'Guest (share link)' };
}

export function presenceRoutes(d: ApiDeps): AnyRoute[] {
  const { ws, ac } = d;
  return [
    route({
      method: 'put', path: '/api/workspaces/:id/presence', summary: 'I am here, looking from this camera (heartbeat at least every 5 s; gone 15 s after the last)', tags: ['presence'], auth: 'public',
      params: WsParams,
      body: z.object({ camera: Camera, color: z.string().regex(/^#[0-9a-fA-F]{6}$/, 'a colour is #rrggbb').optional() }).strict(),
      responses: { 200: { description: 'my entry', schema: Entry } },
      async handler({ principal, params, body }) {
        await ws.require(principal, params.id, 'view');
        const w = who(principal);
        return ac.presence.beat(params.id, w.key, w.name, body.camera, body.color?.toLowerCase());
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/presence', summary: 'Who is in the workspace now, with their cameras', tags: ['presence'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'users present', schema: z.object({ users: z.array(Entry) }) } },
      async handler({ principal, params }) {
        await ws.require(principal, params.id, 'view');
        return { users: ac.presence.list(params.id) };
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/presence', summary: 'I left the workspace (else I am gone 15 s after my last heartbeat)', tags: ['presence'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'left', schema: Ok } },
      async handler({ principal, params }) {
        await ws.require(principal, params.id, 'view');
        ac.presence.leave(params.id, who(principal).key);
        return { ok: true as const };
      },
    }),
  ];
}
