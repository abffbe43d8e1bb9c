/** Workspaces: list, create, read, change, delete; the datasets they show. */
import { z } from 'zod';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { DatasetId, Element, Id, WorkspaceCreate, WorkspacePatch } from '../schemas.ts';
import { Err, Ok, Workspace, WsParams, type ApiDeps } from './shared.ts';

export function workspaceRoutes(d: ApiDeps): AnyRoute[] {
  const { ac, ws, canSee, changed } = d;
  return [
    route({
      method: 'get', path: '/api/workspaces', summary: 'My workspaces (owned and joined)', tags: ['workspaces'], auth: 'user',
      responses: { 200: { description: 'workspaces', schema: z.object({ workspaces: z.array(Workspace) }) } },
      handler: async ({ principal }) => ({ workspaces: await ws.listFor(principal) }),
    }),
    route({
      method: 'post', path: '/api/workspaces', summary: 'Create a private workspace over datasets I may view', tags: ['workspaces'], auth: 'user',
      body: WorkspaceCreate,
      responses: { 201: { description: 'created', schema: Workspace }, 404: Err('a dataset is not visible') },
      async handler({ principal, body, status }) {
        status(201);
        const out = await ws.create(principal, body, canSee(principal));
        await changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id', summary: 'A workspace with its datasets and elements (owner, members, share links)', tags: ['workspaces'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'the workspace; `changeSeq`: follow /events?since=changeSeq to miss nothing after this read', schema: Workspace.extend({ elements: z.array(Element), changeSeq: z.number() }) }, 404: Err('no such workspace (or not visible)') },
      handler({ principal, params }) {
        // One transaction: the elements and the change sequence they correspond to. The sequence is read
        // first: where the reads are not one snapshot (PostgreSQL's read committed), a change committed
        // between them is in the elements and replayed after changeSeq too, never missed.
        return ac.db.transaction(async (tx) => {
          const changeSeq = await ws.lastSeq(tx);
          const { ws: w, level } = await ws.require(principal, params.id, 'view', tx);
          return { ...w, level, elements: await ws.elements(principal, params.id, undefined, tx), changeSeq };
        });
      },
    }),
    route({
      method: 'patch', path: '/api/workspaces/:id', summary: 'Rename (owner) or change the render configuration (editors); needs the current version', tags: ['workspaces'], auth: 'public',
      params: WsParams, body: WorkspacePatch,
      responses: { 200: { description: 'updated', schema: Workspace }, 409: Err('stale version: the current workspace is in error.current') },
      async handler({ principal, params, body }) {
        // A layer drawing an uploaded file names a file of this workspace (deleting the file drops the layer).
        const layers = body.renderConfig?.contextLayers ?? [];
        if (layers.some((l) => l.file)) {
          await ws.require(principal, params.id, 'edit');
          const missing = new Set(await ac.contextFiles.missing(params.id, layers.flatMap((l) => (l.file ? [l.file] : []))));
          const i = layers.findIndex((l) => l.file && missing.has(l.file));
          if (i >= 0) throw new HttpError(400, 'bad_request', `body.renderConfig.contextLayers.${i}.file: no uploaded file ${layers[i].file} in workspace ${params.id}`);
        }
        const out = await ws.update(principal, params.id, body);
        await changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id', summary: 'Delete a workspace and everything in it (owner)', tags: ['workspaces'], auth: 'user',
      params: WsParams, responses: { 200: { description: 'deleted', schema: Ok } },
      async handler({ principal, params }) {
        await ws.delete(principal, params.id);
        await changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Add a dataset I may view to a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      async handler({ principal, params }) {
        const out = await ws.addDataset(principal, params.id, params.dataset, canSee(principal));
        await changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Remove a dataset from a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      async handler({ principal, params }) {
        const out = await ws.removeDataset(principal, params.id, params.dataset);
        await changed();
        return out;
      },
    }),
  ];
}
