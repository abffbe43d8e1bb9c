/** Elements of a workspace (annotations, measurements, selections, saved views), versioned: a stale write is a 409. */
import { z } from 'zod';
import { route, type AnyRoute } from '../routes.ts';
import { Element, ElementCreate, ElementUpdate, ELEMENT_KINDS } from '../schemas.ts';
import { ElParams, Err, Ok, WsParams, kindData, type ApiDeps } from './shared.ts';

export function elementRoutes(d: ApiDeps): AnyRoute[] {
  const { ws, measured, changed } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/elements', summary: 'Annotations, measurements, selections and saved views of a workspace', tags: ['elements'], auth: 'public',
      params: WsParams, query: z.object({ kind: z.enum(ELEMENT_KINDS).optional() }).strict(),
      responses: { 200: { description: 'elements', schema: z.object({ elements: z.array(Element) }) } },
      handler: async ({ principal, params, query }) => ({ elements: await ws.elements(principal, params.id, query.kind) }),
    }),
    route({
      method: 'post', path: '/api/workspaces/:id/elements', summary: 'Add an element (editors); measurements get their result computed', tags: ['elements'], auth: 'public',
      params: WsParams, body: ElementCreate,
      responses: { 201: { description: 'created', schema: Element }, 400: Err('invalid element') },
      async handler({ principal, params, body, status }) {
        const { ws: w } = await ws.require(principal, params.id, 'edit');
        const data = kindData(body.kind, body.data);
        const result = await measured(principal, w, body.kind, data);
        status(201);
        const out = await ws.createElement(principal, params.id, body.kind, data, result);
        await changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/elements/:element', summary: 'One element', tags: ['elements'], auth: 'public',
      params: ElParams, responses: { 200: { description: 'the element', schema: Element } },
      handler: ({ principal, params }) => ws.element(principal, params.id, params.element),
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/elements/:element', summary: 'Replace an element\'s data; refused with 409 and the current element when its version moved on', tags: ['elements'], auth: 'public',
      params: ElParams, body: ElementUpdate,
      responses: { 200: { description: 'updated', schema: Element }, 409: Err('stale version: the current element is in error.current') },
      async handler({ principal, params, body }) {
        const { ws: w } = await ws.require(principal, params.id, 'edit');
        const cur = await ws.element(principal, params.id, params.element);
        const data = kindData(cur.kind, body.data);
        const result = await measured(principal, w, cur.kind, data);
        const out = await ws.updateElement(principal, params.id, params.element, body.version, data, result);
        await changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/elements/:element', summary: 'Delete an element at a known version', tags: ['elements'], auth: 'public',
      params: ElParams, query: z.object({ version: z.coerce.number().int().positive() }).strict(),
      responses: { 200: { description: 'deleted', schema: Ok }, 409: Err('stale version') },
      async handler({ principal, params, query }) {
        await ws.deleteElement(principal, params.id, params.element, query.version);
        await changed();
        return { ok: true as const };
      },
    }),
  ];
}
