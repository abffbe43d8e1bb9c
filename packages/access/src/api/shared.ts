/**
 * What the route modules of the collaborative API share: the services and the rules built on them (who may
 * see a dataset, who manages its rights, measuring an element, telling the change streams), and the response
 * schemas more than one resource answers with.
 */
import { z } from 'zod';
import type { AccessControl } from '../control.ts';
import { HttpError } from '../errors.ts';
import type { Principal } from '../principal.ts';
import { atLeast, datasetLevel } from '../rights.ts';
import { ElementSchemas, Id, type ElementKind } from '../schemas.ts';
import type { WorkspaceRecord } from '../workspaces.ts';

export const User = z.object({ id: z.string(), username: z.string(), displayName: z.string(), role: z.enum(['user', 'admin']) });
export const Workspace = z.object({
  id: z.string(), ownerId: z.string(), name: z.string(), description: z.string(), renderConfig: z.record(z.string(), z.unknown()),
  version: z.number(), created: z.string(), updated: z.string(), datasets: z.array(z.string()), level: z.string().optional(),
});
export const Err = (d: string) => ({ description: d });
export const WsParams = z.object({ id: Id }).strict();
export const ElParams = z.object({ id: Id, element: Id }).strict();
export const Ok = z.object({ ok: z.literal(true) });

/** An element's data checked against the schema of its kind (a 400 naming the fields under body.data). */
export function kindData(kind: ElementKind, data: unknown): unknown {
  const r = ElementSchemas[kind].safeParse(data);
  if (!r.success) {
    throw new HttpError(400, 'bad_request', r.error.issues.slice(0, 10).map((i) => `body.data${i.path.length ? `.${i.path.join('.')}` : ''}: ${i.message}`).join('; '));
  }
  return r.data;
}

export interface ApiDeps {
  ac: AccessControl;
  users: AccessControl['users'];
  ws: AccessControl['workspaces'];
  datasets: AccessControl['datasets'];
  /** Whether the principal may view a dataset (it exists and they have view rights). */
  canSee(p: Principal): (datasetId: string) => Promise<boolean>;
  /** 404 unless the principal sees the dataset, 403 unless they are its admin. */
  needDatasetAdmin(p: Principal, id: string): Promise<void>;
  /** The derived values of a measurement element (undefined for other kinds, or without a measure function). */
  measured(p: Principal, w: WorkspaceRecord, kind: ElementKind, data: unknown): Promise<unknown>;
  /** Push local writes to the change streams at once (this process's, and the others' over pub-sub). */
  changed(): Promise<void>;
  /** A credential or a right ended here: the open streams re-check at once (others within streams.checkMs). */
  credentialsEnded(): Promise<void>;
}

export function apiDeps(ac: AccessControl): ApiDeps {
  const { users, workspaces: ws, datasets } = ac;
  const canSee = (p: Principal) => async (d: string) => ac.opts.datasetExists(d) && atLeast(await datasetLevel(ac.db, p, d), 'view');
  return {
    ac, users, ws, datasets, canSee,
    async needDatasetAdmin(p, id) {
      const level = ac.opts.datasetExists(id) ? await datasetLevel(ac.db, p, id) : 'none';
      if (!atLeast(level, 'view')) throw new HttpError(404, 'not_found', `no dataset ${id}`);
      if (!atLeast(level, 'admin')) throw new HttpError(403, 'forbidden', `managing the rights of dataset ${id} needs admin rights on it`);
    },
    async measured(p, w, kind, data) {
      if (kind !== 'measurement' || !ac.opts.measure) return undefined;
      return ac.opts.measure(data, { canView: canSee(p), workspaceDatasets: w.datasets });
    },
    changed: () => ac.hub.changed(),
    credentialsEnded: () => ac.streams.recheck(),
  };
}
