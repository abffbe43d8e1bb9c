/** The change stream of a workspace (server-sent events, resumable; ends with access.ended when the credentials do). */
import { z } from 'zod';
import { route, type AnyRoute } from '../routes.ts';
import { WsParams, type ApiDeps } from './shared.ts';

export function eventRoutes(d: ApiDeps): AnyRoute[] {
  const { ac, ws } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/events', summary: 'Server-sent events of every change in the workspace (resume with Last-Event-ID); the last event is access.ended when the credentials end', tags: ['elements'], auth: 'public',
      params: WsParams, query: z.object({ since: z.coerce.number().int().min(0).optional() }).strict(),
      responses: { 200: { description: 'text/event-stream of change events' } },
      async handler({ req, res, principal, params, query }) {
        await ws.require(principal, params.id, 'view');
        const lastHeader = Number(req.headers['last-event-id']);
        const from = Number.isInteger(lastHeader) && lastHeader >= 0 ? lastHeader : query.since ?? await ws.lastSeq();
        ac.streams.serve(req, res, principal, params.id, from);
        return undefined;
      },
    }),
  ];
}
