/**
 * GeoJSON / KML files uploaded to a workspace as context layers (table context_files). A file is checked
 * before anything is written (a bad file stores nothing), then written with its change event in one
 * transaction. Deleting a file also drops the render configuration's layers that draw it, in the same
 * transaction, so no layer points at a file that is gone.
 */
import type { AccessDb } from '../db.ts';
import { HttpError } from '../errors.ts';
import type { Principal } from '../principal.ts';
import { newId } from '../secrets.ts';
import type { Workspaces } from '../workspaces.ts';
import { ContextFileError, parseGeoJson } from './geojson-check.ts';
import { parseKml } from './kml-check.ts';

export type ContextFileKind = 'geojson' | 'kml';

export interface ContextFileInfo {
  id: string; name: string; kind: ContextFileKind; bytes: number; features: number; url: string; createdAt: string;
}

/** The media types of each kind: what an upload may be sent as, and the first is what it is served as. */
export const CONTEXT_FILE_TYPES: Record<ContextFileKind, string[]> = {
  geojson: ['application/geo+json', 'application/json'],
  kml: ['application/vnd.google-earth.kml+xml', 'application/xml', 'text/xml'],
};

export interface ContextFileLimits {
  /** Largest file, bytes (default 20 MiB: a city's building footprints as GeoJSON, well beyond what draws smoothly). */
  fileBytes: number;
  /** All files of one workspace together, bytes (default 200 MiB). */
  workspaceBytes: number;
}
export const DEFAULT_CONTEXT_LIMITS: ContextFileLimits = { fileBytes: 20 * 1024 * 1024, workspaceBytes: 200 * 1024 * 1024 };

interface Row { id: string; workspace_id: string; name: string; kind: ContextFileKind; bytes: number; features: number; created: string }

const url = (ws: string, id: string) => `/api/workspaces/${ws}/context-files/${id}`;
const info = (r: Row): ContextFileInfo => ({ id: r.id, name: r.name, kind: r.kind, bytes: r.bytes, features: r.features, url: url(r.workspace_id, r.id), createdAt: r.created });

/** Which kind a Content-Type names (parameters such as charset ignored); null for none of them. */
export function kindOfType(contentType: string | undefined): ContextFileKind | null {
  const t = String(contentType ?? '').split(';')[0].trim().toLowerCase();
  for (const [k, types] of Object.entries(CONTEXT_FILE_TYPES)) if (types.includes(t)) return k as ContextFileKind;
  return null;
}

/** Checks the bytes of a kind: a 400 naming the problem, or the number of features. */
export function checkContextFile(kind: ContextFileKind, data: Buffer, name: string): { features: number } {
  try {
    return kind === 'geojson' ? parseGeoJson(data) : parseKml(data);
  } catch (e) {
    if (e instanceof ContextFileError) throw new HttpError(400, 'bad_request', `${name}: not a valid ${kind === 'geojson' ? 'GeoJSON' : 'KML'} file: ${e.message}`);
    throw e;
  }
}

export class ContextFiles {
  constructor(private readonly db: AccessDb, private readonly ws: Workspaces, readonly limits: ContextFileLimits = DEFAULT_CONTEXT_LIMITS) {}

  async list(p: Principal, wsId: string): Promise<ContextFileInfo[]> {
    await this.ws.require(p, wsId, 'view');
    return (await this.db.all<Row>('SELECT id, workspace_id, name, kind, bytes, features, created FROM context_files WHERE workspace_id = ? ORDER BY created, id', [wsId])).map(info);
  }

  /** The file and its bytes (view right on the workspace); 404 when it is not in this workspace. */
  async get(p: Principal, wsId: string, id: string): Promise<ContextFileInfo & { data: Buffer }> {
    await this.ws.require(p, wsId, 'view');
    const r = await this.db.get<Row & { data: Uint8Array }>('SELECT * FROM context_files WHERE id = ? AND workspace_id = ?', [id, wsId]);
    if (!r) throw new HttpError(404, 'not_found', `no context file ${id} in workspace ${wsId}`);
    const data = Buffer.isBuffer(r.data) ? r.data : Buffer.from(r.data.buffer, r.data.byteOffset, r.data.byteLength);
    return { ...info(r), data };
  }

  /** Store a checked file (edit right). The checks run before the write transaction: it holds only the insert. */
  async add(p: Principal, wsId: string, o: { name: string; kind: ContextFileKind; data: Buffer }): Promise<ContextFileInfo> {
    await this.ws.require(p, wsId, 'edit');
    const { features } = checkContextFile(o.kind, o.data, o.name);
    const id = newId('f'), by = p.user?.id ?? null;
    return this.ws.write(async (tx) => {
      await this.ws.require(p, wsId, 'edit', tx); // again, inside the transaction: the rights may have moved meanwhile
      const used = Number((await tx.get<{ b: number }>('SELECT CAST(coalesce(sum(bytes), 0) AS BIGINT) AS b FROM context_files WHERE workspace_id = ?', [wsId]))!.b);
      if (used + o.data.length > this.limits.workspaceBytes) {
        throw new HttpError(413, 'payload_too_large', `the workspace's context files would take ${used + o.data.length} bytes, more than the ${this.limits.workspaceBytes} allowed: delete some first`);
      }
      await tx.run('INSERT INTO context_files (id, workspace_id, name, kind, bytes, features, data, created_by, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)',
        [id, wsId, o.name, o.kind, o.data.length, features, o.data, by, new Date().toISOString()]);
      const out = info((await tx.get<Row>('SELECT id, workspace_id, name, kind, bytes, features, created FROM context_files WHERE id = ?', [id]))!);
      await this.ws.event(tx, wsId, 'context-file.added', { file: out }, by);
      return out;
    });
  }

  /** Delete a file (edit right) and the layers of the render configuration that draw it; answers how many went. */
  delete(p: Principal, wsId: string, id: string): Promise<{ layersRemoved: number }> {
    return this.ws.write(async (tx) => {
      const { ws } = await this.ws.require(p, wsId, 'edit', tx);
      if (!(await tx.run('DELETE FROM context_files WHERE id = ? AND workspace_id = ?', [id, wsId])).changes) {
        throw new HttpError(404, 'not_found', `no context file ${id} in workspace ${wsId}`);
      }
      const by = p.user?.id ?? null;
      await this.ws.event(tx, wsId, 'context-file.deleted', { file: { id } }, by);
      const layers = Array.isArray(ws.renderConfig.contextLayers) ? ws.renderConfig.contextLayers as { file?: string }[] : [];
      const kept = layers.filter((l) => l.file !== id);
      if (kept.length !== layers.length) await this.ws.updateIn(tx, p, wsId, { version: ws.version, renderConfig: { ...ws.renderConfig, contextLayers: kept } });
      return { layersRemoved: layers.length - kept.length };
    });
  }

  /** The files layers name that are not in the workspace (a PATCH naming one is refused). */
  async missing(wsId: string, ids: string[]): Promise<string[]> {
    const have = new Set((await this.db.all<{ id: string }>('SELECT id FROM context_files WHERE workspace_id = ?', [wsId])).map((r) => r.id));
    return ids.filter((i) => !have.has(i));
  }
}
