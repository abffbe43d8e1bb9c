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
      handler: ({ principal }) => ({ workspaces: ws.listFor(principal) }),
    }),
    route({
      method: 'post', path: '/api/workspaces', summary: 'Create a private workspace over datasets I may view', tags: ['workspaces'], auth: 'user',
      body: WorkspaceCreate,
      responses: { 201: { description: 'created', schema: Workspace }, 404: Err('a dataset is not visible') },
      handler({ principal, body, status }) {
        status(201);
        const out = ws.create(principal, body, canSee(principal));
        changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id', summary: 'A workspace with its datasets and elements (owner, members, share links)', tags: ['workspaces'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'the workspace; `changeSeq`: follow /events?since=changeSeq to miss nothing after this read', schema: Workspace.extend({ elements: z.array(Element), changeSeq: z.number() }) }, 404: Err('no such workspace (or not visible)') },
      handler({ principal, params }) {
        // One read transaction: the elements and the change sequence they correspond to.
        return ac.db.transaction(() => {
          const { ws: w, level } = ws.require(principal, params.id, 'view');
          return { ...w, level, elements: ws.elements(principal, params.id), changeSeq: ws.lastSeq() };
        })();
      },
    }),
    route({
      method: 'patch', path: '/api/workspaces/:id', summary: 'Rename (owner) or change the render configuration (editors); needs the current version', tags: ['workspaces'], auth: 'public',
      params: WsParams, body: WorkspacePatch,
      responses: { 200: { description: 'updated', schema: Workspace }, 409: Err('stale version: the current workspace is in error.current') },
      handler({ principal, params, body }) {
        // A layer drawing an uploaded file names a file of this workspace (deleting the file drops the layer).
        const layers = body.renderConfig?.contextLayers ?? [];
        if (layers.some((l) => l.file)) {
          ws.require(principal, params.id, 'edit');
          const missing = new Set(ac.contextFiles.missing(params.id, layers.flatMap((l) => (l.file ? [l.file] : []))));
          const i = layers.findIndex((l) => l.file && missing.has(l.file));
          if (i >= 0) throw new HttpError(400, 'bad_request', `body.renderConfig.contextLayers.${i}.file: no uploaded file ${layers[i].file} in workspace ${params.id}`);
        }
        const out = ws.update(principal, params.id, body);
        changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id', summary: 'Delete a workspace and everything in it (owner)', tags: ['workspaces'], auth: 'user',
      params: WsParams, responses: { 200: { description: 'deleted', schema: Ok } },
      handler({ principal, params }) {
        ws.delete(principal, params.id);
        changed();
        return { ok: true as const };
      },
    }),
    route({
      method: 'put', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Add a dataset I may view to a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      handler({ principal, params }) {
        const out = ws.addDataset(principal, params.id, params.dataset, canSee(principal));
        changed();
        return out;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/datasets/:dataset', summary: 'Remove a dataset from a workspace (owner)', tags: ['workspaces'], auth: 'user',
      params: z.object({ id: Id, dataset: DatasetId }).strict(), responses: { 200: { description: 'the workspace', schema: Workspace } },
      handler({ principal, params }) {
        const out = ws.removeDataset(principal, params.id, params.dataset);
        changed();
        return out;
      },
    }),
  ];
}
