/**
 * Workspaces, their datasets, members, elements (annotations, measurements, selections, saved views), share
 * links and the change feed. Every write is one transaction that also appends its event to `changes`, so the
 * feed (pushed to clients by the change hub) never misses or invents a change. Elements and workspaces carry
 * a version: a write naming another version than the stored one is refused (409 with the current state).
 */
import { stmt, type AccessDb } from './db.ts';
import { HttpError } from './errors.ts';
import type { Principal } from './principal.ts';
import { newId, newSecret, sha256 } from './secrets.ts';
import type { ElementKind, ElementRecord } from './schemas.ts';

export type WorkspaceLevel = 'none' | 'view' | 'edit' | 'owner';
const RANK: Record<WorkspaceLevel, number> = { none: 0, view: 1, edit: 2, owner: 3 };

export interface WorkspaceRecord {
  id: string; ownerId: string; name: string; description: string; renderConfig: Record<string, unknown>;
  version: number; created: string; updated: string; datasets: string[];
}

export interface LinkRecord { id: string; workspaceId: string; scope: 'view' | 'edit'; created: string; createdBy: string; expires: number | null; revoked: boolean }

interface WsRow { id: string; owner_id: string; name: string; description: string; render_config: string; version: number; created: string; updated: string }
interface ElRow { id: string; workspace_id: string; kind: ElementKind; data: string; result: string | null; version: number; created_by: string | null; updated_by: string | null; created: string; updated: string }

const iso = () => new Date().toISOString();

/**
 * When a share link `l` works (its workspace `lw`, its creator `lc` joined): not revoked, not expired, made
 * by someone who may still share the workspace (its owner, or an administrator), not disabled. The one
 * home of this rule: opening a link and the memberships made through one both test it.
 */
const NOW_MS = "CAST((julianday('now') - 2440587.5) * 86400000 AS INTEGER)";
const LINK_WORKS = `(l.revoked = 0 AND (l.expires IS NULL OR l.expires >= ${NOW_MS}) AND lc.disabled = 0 AND (lc.id = lw.owner_id OR lc.role = 'admin'))`;
/**
 * Memberships `m` that hold: granted directly (via_link NULL), or made by opening an edit link that still
 * works. A member who joined by a link loses the membership when the link is revoked or expires.
 */
const MEMBER_JOIN = 'LEFT JOIN share_links l ON l.id = m.via_link LEFT JOIN workspaces lw ON lw.id = l.workspace_id LEFT JOIN users lc ON lc.id = l.created_by';
const MEMBER_HOLDS = `(m.via_link IS NULL OR ${LINK_WORKS})`;
const el = (r: ElRow): ElementRecord => ({
  id: r.id, workspaceId: r.workspace_id, kind: r.kind, data: JSON.parse(r.data), ...(r.result ? { result: JSON.parse(r.result) } : {}),
  version: r.version, createdBy: r.created_by, updatedBy: r.updated_by, created: r.created, updated: r.updated,
});

export class Workspaces {
  constructor(private readonly db: AccessDb) {}

  private row(id: string): WsRow | undefined {
    return this.db.prepare('SELECT * FROM workspaces WHERE id = ?').get(id) as WsRow | undefined;
  }

  private record(r: WsRow): WorkspaceRecord {
    const datasets = (this.db.prepare('SELECT dataset_id FROM workspace_datasets WHERE workspace_id = ? ORDER BY dataset_id').all(r.id) as { dataset_id: string }[]).map((d) => d.dataset_id);
    return { id: r.id, ownerId: r.owner_id, name: r.name, description: r.description, renderConfig: JSON.parse(r.render_config), version: r.version, created: r.created, updated: r.updated, datasets };
  }

  /** Append a change to the feed; call inside the write's transaction (context files use it too). */
  event(workspaceId: string, type: string, payload: Record<string, unknown>, by: string | null): void {
    this.db.prepare('INSERT INTO changes (workspace_id, event, created) VALUES (?, ?, ?)').run(workspaceId, JSON.stringify({ type, by, ...payload }), Date.now());
  }

  /** What the principal may do in the workspace: owner (or an admin), edit, view or nothing. */
  level(p: Principal, id: string): WorkspaceLevel {
    const r = this.row(id);
    if (!r) return 'none';
    let level: WorkspaceLevel = 'none';
    if (p.user) {
      if (p.user.role === 'admin' || r.owner_id === p.user.id) return 'owner';
      const m = stmt(this.db, `SELECT m.level FROM workspace_members m ${MEMBER_JOIN} WHERE m.workspace_id = ? AND m.user_id = ? AND ${MEMBER_HOLDS}`)
        .get(id, p.user.id) as { level: 'view' | 'edit' } | undefined;
      if (m) level = m.level;
    }
    if (p.link && p.link.workspaceId === id && RANK[p.link.scope] > RANK[level]) level = p.link.scope;
    return level;
  }

  /** The workspace when the principal may see it at `need` or more; 404 otherwise (its existence stays hidden). */
  require(p: Principal, id: string, need: WorkspaceLevel): { ws: WorkspaceRecord; level: WorkspaceLevel } {
    const level = this.level(p, id);
    if (level === 'none') throw new HttpError(404, 'not_found', `no workspace ${id}`);
    if (RANK[level] < RANK[need]) throw new HttpError(403, 'forbidden', `this needs ${need} rights on the workspace (you have ${level})`);
    return { ws: this.record(this.row(id)!), level };
  }

  listFor(p: Principal): (WorkspaceRecord & { level: WorkspaceLevel })[] {
    if (!p.user) return [];
    const rows = p.user.role === 'admin'
      ? this.db.prepare('SELECT * FROM workspaces ORDER BY updated DESC').all() as WsRow[]
      : this.db.prepare(`SELECT w.* FROM workspaces w WHERE w.owner_id = ?
          UNION SELECT w.* FROM workspaces w JOIN workspace_members m ON m.workspace_id = w.id ${MEMBER_JOIN} WHERE m.user_id = ? AND ${MEMBER_HOLDS}
          ORDER BY updated DESC`).all(p.user.id, p.user.id) as WsRow[];
    return rows.map((r) => ({ ...this.record(r), level: this.level(p, r.id) }));
  }

  create(p: Principal, o: { name: string; description: string; datasets: string[]; renderConfig: Record<string, unknown> }, canSee: (datasetId: string) => boolean): WorkspaceRecord {
    if (!p.user) throw new HttpError(401, 'unauthorized', 'log in first');
    for (const d of o.datasets) if (!canSee(d)) throw new HttpError(404, 'not_found', `no dataset ${d}`);
    const id = newId('w');
    this.db.transaction(() => {
      this.db.prepare('INSERT INTO workspaces (id, owner_id, name, description, render_config, version, created, updated) VALUES (?, ?, ?, ?, ?, 1, ?, ?)')
        .run(id, p.user!.id, o.name, o.description, JSON.stringify(o.renderConfig), iso(), iso());
      const add = this.db.prepare('INSERT OR IGNORE INTO workspace_datasets (workspace_id, dataset_id) VALUES (?, ?)');
      for (const d of o.datasets) add.run(id, d);
      this.event(id, 'workspace.created', {}, p.user!.id);
    })();
    return this.record(this.row(id)!);
  }

  update(p: Principal, id: string, patch: { version: number; name?: string; description?: string; renderConfig?: Record<string, unknown> }): WorkspaceRecord {
    return this.db.transaction(() => {
      const { ws } = this.require(p, id, 'edit');
      if (patch.version !== ws.version) throw new HttpError(409, 'version_conflict', `workspace ${id} is at version ${ws.version}, not ${patch.version}: reload and apply your change again`, { current: ws });
      if ((patch.name !== undefined || patch.description !== undefined) && this.level(p, id) !== 'owner') {
        throw new HttpError(403, 'forbidden', 'only the owner may rename the workspace');
      }
      this.db.prepare('UPDATE workspaces SET name = ?, description = ?, render_config = ?, version = version + 1, updated = ? WHERE id = ?')
        .run(patch.name ?? ws.name, patch.description ?? ws.description, JSON.stringify(patch.renderConfig ?? ws.renderConfig), iso(), id);
      const out = this.record(this.row(id)!);
      this.event(id, 'workspace.updated', { workspace: out }, p.user?.id ?? null);
      return out;
    }).immediate();
  }

  delete(p: Principal, id: string): void {
    this.db.transaction(() => {
      this.require(p, id, 'owner');
      this.db.prepare('DELETE FROM workspaces WHERE id = ?').run(id);
      this.event(id, 'workspace.deleted', {}, p.user?.id ?? null);
    }).immediate();
  }

  addDataset(p: Principal, id: string, datasetId: string, canSee: (datasetId: string) => boolean): WorkspaceRecord {
    return this.db.transaction(() => {
      this.require(p, id, 'owner');
      if (!canSee(datasetId)) throw new HttpError(404, 'not_found', `no dataset ${datasetId}`);
      const added = this.db.prepare('INSERT OR IGNORE INTO workspace_datasets (workspace_id, dataset_id) VALUES (?, ?)').run(id, datasetId).changes;
      if (added) this.event(id, 'dataset.added', { dataset: datasetId }, p.user?.id ?? null);
      return this.record(this.row(id)!);
    }).immediate();
  }

  removeDataset(p: Principal, id: string, datasetId: string): WorkspaceRecord {
    return this.db.transaction(() => {
      this.require(p, id, 'owner');
      if (this.db.prepare('DELETE FROM workspace_datasets WHERE workspace_id = ? AND dataset_id = ?').run(id, datasetId).changes) {
        this.event(id, 'dataset.removed', { dataset: datasetId }, p.user?.id ?? null);
      }
      return this.record(this.row(id)!);
    }).immediate();
  }

  // --- members

  members(p: Principal, id: string): { user: string; level: 'view' | 'edit'; viaLink: string | null; created: string }[] {
    this.require(p, id, 'view');
    return (this.db.prepare(`SELECT m.user_id, m.level, m.via_link, m.created FROM workspace_members m ${MEMBER_JOIN}
      WHERE m.workspace_id = ? AND ${MEMBER_HOLDS} ORDER BY m.created`).all(id) as
      { user_id: string; level: 'view' | 'edit'; via_link: string | null; created: string }[]).map((m) => ({ user: m.user_id, level: m.level, viaLink: m.via_link, created: m.created }));
  }

  setMember(p: Principal, id: string, userId: string, level: 'view' | 'edit'): void {
    this.db.transaction(() => {
      const { ws } = this.require(p, id, 'owner');
      if (userId === ws.ownerId) throw new HttpError(400, 'bad_request', 'the owner is not a member of their own workspace');
      if (!this.db.prepare('SELECT 1 FROM users WHERE id = ? AND disabled = 0').get(userId)) throw new HttpError(404, 'not_found', `no user ${userId}`);
      // A direct grant: the membership no longer hangs on the link it may have been made through.
      this.db.prepare(`INSERT INTO workspace_members (workspace_id, user_id, level, via_link, created) VALUES (?, ?, ?, NULL, ?)
        ON CONFLICT(workspace_id, user_id) DO UPDATE SET level = excluded.level, via_link = NULL`).run(id, userId, level, iso());
      this.event(id, 'member.set', { user: userId, level }, p.user?.id ?? null);
    }).immediate();
  }

  removeMember(p: Principal, id: string, userId: string): void {
    this.db.transaction(() => {
      // Owners remove anyone; a member may leave.
      if (p.user?.id !== userId) this.require(p, id, 'owner'); else this.require(p, id, 'view');
      if (!this.db.prepare('DELETE FROM workspace_members WHERE workspace_id = ? AND user_id = ?').run(id, userId).changes) throw new HttpError(404, 'not_found', `user ${userId} is not a member`);
      this.event(id, 'member.removed', { user: userId }, p.user?.id ?? null);
    }).immediate();
  }

  // --- elements

  elements(p: Principal, id: string, kind?: ElementKind): ElementRecord[] {
    this.require(p, id, 'view');
    const rows = kind
      ? this.db.prepare('SELECT * FROM elements WHERE workspace_id = ? AND kind = ? ORDER BY created, id').all(id, kind)
      : this.db.prepare('SELECT * FROM elements WHERE workspace_id = ? ORDER BY created, id').all(id);
    return (rows as ElRow[]).map(el);
  }

  element(p: Principal, id: string, elementId: string): ElementRecord {
    this.require(p, id, 'view');
    const r = this.db.prepare('SELECT * FROM elements WHERE id = ? AND workspace_id = ?').get(elementId, id) as ElRow | undefined;
    if (!r) throw new HttpError(404, 'not_found', `no element ${elementId} in workspace ${id}`);
    return el(r);
  }

  createElement(p: Principal, id: string, kind: ElementKind, data: unknown, result?: unknown): ElementRecord {
    return this.db.transaction(() => {
      this.require(p, id, 'edit');
      const eid = newId('e'), by = p.user?.id ?? null;
      this.db.prepare('INSERT INTO elements (id, workspace_id, kind, data, result, version, created_by, updated_by, created, updated) VALUES (?, ?, ?, ?, ?, 1, ?, ?, ?, ?)')
        .run(eid, id, kind, JSON.stringify(data), result === undefined ? null : JSON.stringify(result), by, by, iso(), iso());
      const out = el(this.db.prepare('SELECT * FROM elements WHERE id = ?').get(eid) as ElRow);
      this.event(id, 'element.created', { element: out }, by);
      return out;
    }).immediate();
  }

  /** Compare-and-set: refused with 409 and the current element when `version` is not the stored one. */
  updateElement(p: Principal, id: string, elementId: string, version: number, data: unknown, result?: unknown): ElementRecord {
    return this.db.transaction(() => {
      const cur = this.element(p, id, elementId);
      this.require(p, id, 'edit');
      if (cur.version !== version) throw new HttpError(409, 'version_conflict', `element ${elementId} is at version ${cur.version}, not ${version}: reload and apply your change again`, { current: cur });
      const by = p.user?.id ?? null;
      this.db.prepare('UPDATE elements SET data = ?, result = ?, version = version + 1, updated_by = ?, updated = ? WHERE id = ? AND version = ?')
        .run(JSON.stringify(data), result === undefined ? null : JSON.stringify(result), by, iso(), elementId, version);
      const out = el(this.db.prepare('SELECT * FROM elements WHERE id = ?').get(elementId) as ElRow);
      this.event(id, 'element.updated', { element: out }, by);
      return out;
    }).immediate();
  }

  deleteElement(p: Principal, id: string, elementId: string, version: number): void {
    this.db.transaction(() => {
      const cur = this.element(p, id, elementId);
      this.require(p, id, 'edit');
      if (cur.version !== version) throw new HttpError(409, 'version_conflict', `element ${elementId} is at version ${cur.version}, not ${version}`, { current: cur });
      this.db.prepare('DELETE FROM elements WHERE id = ?').run(elementId);
      this.event(id, 'element.deleted', { element: { id: elementId, version } }, p.user?.id ?? null);
    }).immediate();
  }

  // --- share links

  createLink(p: Principal, id: string, scope: 'view' | 'edit', expiresInDays?: number): LinkRecord & { token: string } {
    return this.db.transaction(() => {
      this.require(p, id, 'owner');
      if (!p.user) throw new HttpError(401, 'unauthorized', 'log in first');
      const token = newSecret('vl'), lid = newId('l');
      const expires = expiresInDays ? Date.now() + expiresInDays * 86400_000 : null;
      this.db.prepare('INSERT INTO share_links (id, workspace_id, token_hash, scope, created_by, created, expires) VALUES (?, ?, ?, ?, ?, ?, ?)')
        .run(lid, id, sha256(token), scope, p.user.id, iso(), expires);
      return { ...this.link(lid)!, token };
    }).immediate();
  }

  private link(lid: string): LinkRecord | undefined {
    const r = this.db.prepare('SELECT * FROM share_links WHERE id = ?').get(lid) as { id: string; workspace_id: string; scope: 'view' | 'edit'; created: string; created_by: string; expires: number | null; revoked: number } | undefined;
    return r && { id: r.id, workspaceId: r.workspace_id, scope: r.scope, created: r.created, createdBy: r.created_by, expires: r.expires, revoked: !!r.revoked };
  }

  links(p: Principal, id: string): LinkRecord[] {
    this.require(p, id, 'owner');
    return (this.db.prepare('SELECT id FROM share_links WHERE workspace_id = ? ORDER BY created').all(id) as { id: string }[]).map((r) => this.link(r.id)!);
  }

  /** Revoke a link; the members who joined through it go with it (one transaction, with their events). */
  revokeLink(p: Principal, id: string, lid: string): void {
    this.db.transaction(() => {
      this.require(p, id, 'owner');
      if (!this.db.prepare('UPDATE share_links SET revoked = 1 WHERE id = ? AND workspace_id = ?').run(lid, id).changes) throw new HttpError(404, 'not_found', `no link ${lid}`);
      this.dropLinkMembers(id, p.user?.id ?? null);
    }).immediate();
  }

  /**
   * Delete the memberships of a workspace made through links that no longer work, with a member.removed event
   * each. They already count for nothing (MEMBER_HOLDS); this tells the clients, and lets the user join again.
   */
  private dropLinkMembers(id: string, by: string | null): void {
    const gone = this.db.prepare(`SELECT m.user_id, l.revoked FROM workspace_members m ${MEMBER_JOIN}
      WHERE m.workspace_id = ? AND NOT ${MEMBER_HOLDS}`).all(id) as { user_id: string; revoked: number | null }[];
    const del = this.db.prepare('DELETE FROM workspace_members WHERE workspace_id = ? AND user_id = ?');
    for (const g of gone) {
      del.run(id, g.user_id);
      this.event(id, 'member.removed', { user: g.user_id, reason: g.revoked ? 'link_revoked' : 'link_ended' }, by);
    }
  }

  /** The link a token names, when it is valid now (not revoked, not expired, its creator still able to share). */
  resolveLink(token: string): LinkRecord | null {
    if (typeof token !== 'string' || !token.startsWith('vl_')) return null;
    // A link never grants more than its creator has: only the owner (or an admin) can share (LINK_WORKS).
    const r = stmt(this.db, `SELECT l.id FROM share_links l JOIN workspaces lw ON lw.id = l.workspace_id JOIN users lc ON lc.id = l.created_by
      WHERE l.token_hash = ? AND ${LINK_WORKS}`).get(sha256(token)) as { id: string } | undefined;
    return (r && this.link(r.id)) ?? null;
  }

  /** An edit link opened by a logged-in user makes them an editor of the workspace (while the link works). */
  join(userId: string, link: LinkRecord): boolean {
    if (link.scope !== 'edit') return false;
    return this.db.transaction(() => {
      this.dropLinkMembers(link.workspaceId, null); // a membership through an expired link gives way to this one
      const added = this.db.prepare('INSERT OR IGNORE INTO workspace_members (workspace_id, user_id, level, via_link, created) VALUES (?, ?, ?, ?, ?)')
        .run(link.workspaceId, userId, 'edit', link.id, iso()).changes > 0;
      if (added) this.event(link.workspaceId, 'member.joined', { user: userId }, userId);
      return added;
    }).immediate();
  }

  /** Changes after `seq` (for one workspace, or all), oldest first. */
  changesSince(seq: number, workspaceId?: string, limit = 1000): { seq: number; workspaceId: string; event: Record<string, unknown> }[] {
    const rows = (workspaceId
      ? this.db.prepare('SELECT * FROM changes WHERE seq > ? AND workspace_id = ? ORDER BY seq LIMIT ?').all(seq, workspaceId, limit)
      : this.db.prepare('SELECT * FROM changes WHERE seq > ? ORDER BY seq LIMIT ?').all(seq, limit)) as { seq: number; workspace_id: string; event: string }[];
    return rows.map((r) => ({ seq: r.seq, workspaceId: r.workspace_id, event: JSON.parse(r.event) }));
  }

  lastSeq(): number {
    return (this.db.prepare('SELECT coalesce(max(seq), 0) AS s FROM changes').get() as { s: number }).s;
  }
}
