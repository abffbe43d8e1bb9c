/**
 * Workspaces, their datasets, members, elements (annotations, measurements, selections, saved views), share
 * links and the change feed. Every write is one transaction that also appends its event to `changes`, so the
 * feed (pushed to clients by the change hub) never misses or invents a change. Elements and workspaces carry
 * a version: a write naming another version than the stored one is refused (409 with the current state).
 *
 * A write transaction first takes the 'changes' row of `counters` (`write`): on PostgreSQL that row lock
 * orders the writers as sqlite's BEGIN IMMEDIATE does, so reads-then-writes (versions, memberships) see the
 * latest commit and the feed's seqs become visible in order. Every helper takes the `Sql` to run on: inside
 * a transaction, the transaction's (a sqlite SqlDb waits for its open transaction: a query on it would hang).
 */
import type { Sql } from '@vantage/sql';
import { lockingTransaction, type AccessDb } from './db.ts';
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
 * When a share link `l` works (its workspace `lw`, its creator `lc` joined): not revoked, not expired (the
 * `?` is the time now, ms), made by someone who may still share the workspace (its owner, or an
 * administrator), not disabled. The one home of this rule: opening a link and the memberships made through
 * one both test it.
 */
const LINK_WORKS = "(l.revoked = 0 AND (l.expires IS NULL OR l.expires >= ?) AND lc.disabled = 0 AND (lc.id = lw.owner_id OR lc.role = 'admin'))";
/**
 * Memberships `m` that hold: granted directly (via_link NULL), or made by opening an edit link that still
 * works (one `?`: now). A member who joined by a link loses the membership when the link is revoked or expires.
 */
const MEMBER_JOIN = 'LEFT JOIN share_links l ON l.id = m.via_link LEFT JOIN workspaces lw ON lw.id = l.workspace_id LEFT JOIN users lc ON lc.id = l.created_by';
const MEMBER_HOLDS = `(m.via_link IS NULL OR ${LINK_WORKS})`;
const el = (r: ElRow): ElementRecord => ({
  id: r.id, workspaceId: r.workspace_id, kind: r.kind, data: JSON.parse(r.data), ...(r.result ? { result: JSON.parse(r.result) } : {}),
  version: r.version, createdBy: r.created_by, updatedBy: r.updated_by, created: r.created, updated: r.updated,
});
type LinkRow = { id: string; workspace_id: string; scope: 'view' | 'edit'; created: string; created_by: string; expires: number | null; revoked: number };
const linkRecord = (r: LinkRow): LinkRecord => ({ id: r.id, workspaceId: r.workspace_id, scope: r.scope, created: r.created, createdBy: r.created_by, expires: r.expires, revoked: !!r.revoked });

export class Workspaces {
  constructor(private readonly db: AccessDb) {}

  /** A write transaction of the feed (see the header): takes the 'changes' counter row first. */
  write<T>(fn: (tx: Sql) => Promise<T>): Promise<T> {
    return lockingTransaction(this.db, async (tx) => {
      await tx.run("UPDATE counters SET value = value WHERE name = 'changes'");
      return fn(tx);
    });
  }

  private row(id: string, q: Sql): Promise<WsRow | undefined> {
    return q.get<WsRow>('SELECT * FROM workspaces WHERE id = ?', [id]);
  }

  private async record(r: WsRow, q: Sql): Promise<WorkspaceRecord> {
    const datasets = (await q.all<{ dataset_id: string }>('SELECT dataset_id FROM workspace_datasets WHERE workspace_id = ? ORDER BY dataset_id', [r.id])).map((d) => d.dataset_id);
    return { id: r.id, ownerId: r.owner_id, name: r.name, description: r.description, renderConfig: JSON.parse(r.render_config), version: r.version, created: r.created, updated: r.updated, datasets };
  }

  /** Append a change to the feed; call inside the write's transaction (`write`; context files use it too). */
  async event(tx: Sql, workspaceId: string, type: string, payload: Record<string, unknown>, by: string | null): Promise<void> {
    const seq = (await tx.get<{ value: number }>("UPDATE counters SET value = value + 1 WHERE name = 'changes' RETURNING value"))!.value;
    await tx.run('INSERT INTO changes (seq, workspace_id, event, created) VALUES (?, ?, ?, ?)', [Number(seq), workspaceId, JSON.stringify({ type, by, ...payload }), Date.now()]);
  }

  /** What the principal may do in the workspace: owner (or an admin), edit, view or nothing. */
  async level(p: Principal, id: string, q: Sql = this.db): Promise<WorkspaceLevel> {
    const r = await this.row(id, q);
    if (!r) return 'none';
    let level: WorkspaceLevel = 'none';
    if (p.user) {
      if (p.user.role === 'admin' || r.owner_id === p.user.id) return 'owner';
      const m = await q.get<{ level: 'view' | 'edit' }>(`SELECT m.level FROM workspace_members m ${MEMBER_JOIN} WHERE m.workspace_id = ? AND m.user_id = ? AND ${MEMBER_HOLDS}`,
        [id, p.user.id, Date.now()]);
      if (m) level = m.level;
    }
    if (p.link && p.link.workspaceId === id && RANK[p.link.scope] > RANK[level]) level = p.link.scope;
    return level;
  }

  /** The workspace when the principal may see it at `need` or more; 404 otherwise (its existence stays hidden). */
  async require(p: Principal, id: string, need: WorkspaceLevel, q: Sql = this.db): Promise<{ ws: WorkspaceRecord; level: WorkspaceLevel }> {
    const level = await this.level(p, id, q);
    if (level === 'none') throw new HttpError(404, 'not_found', `no workspace ${id}`);
    if (RANK[level] < RANK[need]) throw new HttpError(403, 'forbidden', `this needs ${need} rights on the workspace (you have ${level})`);
    return { ws: await this.record((await this.row(id, q))!, q), level };
  }

  async listFor(p: Principal): Promise<(WorkspaceRecord & { level: WorkspaceLevel })[]> {
    if (!p.user) return [];
    const rows = p.user.role === 'admin'
      ? await this.db.all<WsRow>('SELECT * FROM workspaces ORDER BY updated DESC')
      : await this.db.all<WsRow>(`SELECT w.* FROM workspaces w WHERE w.owner_id = ?
          UNION SELECT w.* FROM workspaces w JOIN workspace_members m ON m.workspace_id = w.id ${MEMBER_JOIN} WHERE m.user_id = ? AND ${MEMBER_HOLDS}
          ORDER BY updated DESC`, [p.user.id, p.user.id, Date.now()]);
    const out: (WorkspaceRecord & { level: WorkspaceLevel })[] = [];
    for (const r of rows) out.push({ ...(await this.record(r, this.db)), level: await this.level(p, r.id) });
    return out;
  }

  async create(p: Principal, o: { name: string; description: string; datasets: string[]; renderConfig: Record<string, unknown> }, canSee: (datasetId: string) => boolean | Promise<boolean>): Promise<WorkspaceRecord> {
    if (!p.user) throw new HttpError(401, 'unauthorized', 'log in first');
    for (const d of o.datasets) if (!(await canSee(d))) throw new HttpError(404, 'not_found', `no dataset ${d}`);
    const id = newId('w');
    return this.write(async (tx) => {
      await tx.run('INSERT INTO workspaces (id, owner_id, name, description, render_config, version, created, updated) VALUES (?, ?, ?, ?, ?, 1, ?, ?)',
        [id, p.user!.id, o.name, o.description, JSON.stringify(o.renderConfig), iso(), iso()]);
      for (const d of o.datasets) await tx.run('INSERT INTO workspace_datasets (workspace_id, dataset_id) VALUES (?, ?) ON CONFLICT DO NOTHING', [id, d]);
      await this.event(tx, id, 'workspace.created', {}, p.user!.id);
      return this.record((await this.row(id, tx))!, tx);
    });
  }

  update(p: Principal, id: string, patch: { version: number; name?: string; description?: string; renderConfig?: Record<string, unknown> }): Promise<WorkspaceRecord> {
    return this.write((tx) => this.updateIn(tx, p, id, patch));
  }

  /** `update` inside a write transaction of the caller (a context file's deletion drops its layers with it). */
  async updateIn(tx: Sql, p: Principal, id: string, patch: { version: number; name?: string; description?: string; renderConfig?: Record<string, unknown> }): Promise<WorkspaceRecord> {
    const { ws, level } = await this.require(p, id, 'edit', tx);
    if (patch.version !== ws.version) throw new HttpError(409, 'version_conflict', `workspace ${id} is at version ${ws.version}, not ${patch.version}: reload and apply your change again`, { current: ws });
    if ((patch.name !== undefined || patch.description !== undefined) && level !== 'owner') {
      throw new HttpError(403, 'forbidden', 'only the owner may rename the workspace');
    }
    await tx.run('UPDATE workspaces SET name = ?, description = ?, render_config = ?, version = version + 1, updated = ? WHERE id = ?',
      [patch.name ?? ws.name, patch.description ?? ws.description, JSON.stringify(patch.renderConfig ?? ws.renderConfig), iso(), id]);
    const out = await this.record((await this.row(id, tx))!, tx);
    await this.event(tx, id, 'workspace.updated', { workspace: out }, p.user?.id ?? null);
    return out;
  }

  async delete(p: Principal, id: string): Promise<void> {
    await this.write(async (tx) => {
      await this.require(p, id, 'owner', tx);
      await tx.run('DELETE FROM workspaces WHERE id = ?', [id]);
      await this.event(tx, id, 'workspace.deleted', {}, p.user?.id ?? null);
    });
  }

  async addDataset(p: Principal, id: string, datasetId: string, canSee: (datasetId: string) => boolean | Promise<boolean>): Promise<WorkspaceRecord> {
    // The dataset's rights are read before the transaction (`canSee` reads the database itself); the owner
    // right is checked in it. Rights given by mistake are taken back by removing the dataset.
    await this.require(p, id, 'owner');
    if (!(await canSee(datasetId))) throw new HttpError(404, 'not_found', `no dataset ${datasetId}`);
    return this.write(async (tx) => {
      await this.require(p, id, 'owner', tx);
      const added = (await tx.run('INSERT INTO workspace_datasets (workspace_id, dataset_id) VALUES (?, ?) ON CONFLICT DO NOTHING', [id, datasetId])).changes;
      if (added) await this.event(tx, id, 'dataset.added', { dataset: datasetId }, p.user?.id ?? null);
      return this.record((await this.row(id, tx))!, tx);
    });
  }

  removeDataset(p: Principal, id: string, datasetId: string): Promise<WorkspaceRecord> {
    return this.write(async (tx) => {
      await this.require(p, id, 'owner', tx);
      if ((await tx.run('DELETE FROM workspace_datasets WHERE workspace_id = ? AND dataset_id = ?', [id, datasetId])).changes) {
        await this.event(tx, id, 'dataset.removed', { dataset: datasetId }, p.user?.id ?? null);
      }
      return this.record((await this.row(id, tx))!, tx);
    });
  }

  // --- members

  async members(p: Principal, id: string): Promise<{ user: string; level: 'view' | 'edit'; viaLink: string | null; created: string }[]> {
    await this.require(p, id, 'view');
    return (await this.db.all<{ user_id: string; level: 'view' | 'edit'; via_link: string | null; created: string }>(`SELECT m.user_id, m.level, m.via_link, m.created FROM workspace_members m ${MEMBER_JOIN}
      WHERE m.workspace_id = ? AND ${MEMBER_HOLDS} ORDER BY m.created`, [id, Date.now()])).map((m) => ({ user: m.user_id, level: m.level, viaLink: m.via_link, created: m.created }));
  }

  async setMember(p: Principal, id: string, userId: string, level: 'view' | 'edit'): Promise<void> {
    await this.write(async (tx) => {
      const { ws } = await this.require(p, id, 'owner', tx);
      if (userId === ws.ownerId) throw new HttpError(400, 'bad_request', 'the owner is not a member of their own workspace');
      if (!(await tx.get('SELECT 1 FROM users WHERE id = ? AND disabled = 0', [userId]))) throw new HttpError(404, 'not_found', `no user ${userId}`);
      // A direct grant: the membership no longer hangs on the link it may have been made through.
      await tx.run(`INSERT INTO workspace_members (workspace_id, user_id, level, via_link, created) VALUES (?, ?, ?, NULL, ?)
        ON CONFLICT(workspace_id, user_id) DO UPDATE SET level = excluded.level, via_link = NULL`, [id, userId, level, iso()]);
      await this.event(tx, id, 'member.set', { user: userId, level }, p.user?.id ?? null);
    });
  }

  async removeMember(p: Principal, id: string, userId: string): Promise<void> {
    await this.write(async (tx) => {
      // Owners remove anyone; a member may leave.
      if (p.user?.id !== userId) await this.require(p, id, 'owner', tx); else await this.require(p, id, 'view', tx);
      if (!(await tx.run('DELETE FROM workspace_members WHERE workspace_id = ? AND user_id = ?', [id, userId])).changes) throw new HttpError(404, 'not_found', `user ${userId} is not a member`);
      await this.event(tx, id, 'member.removed', { user: userId }, p.user?.id ?? null);
    });
  }

  // --- elements

  async elements(p: Principal, id: string, kind?: ElementKind, q: Sql = this.db): Promise<ElementRecord[]> {
    await this.require(p, id, 'view', q);
    const rows = kind
      ? await q.all<ElRow>('SELECT * FROM elements WHERE workspace_id = ? AND kind = ? ORDER BY created, id', [id, kind])
      : await q.all<ElRow>('SELECT * FROM elements WHERE workspace_id = ? ORDER BY created, id', [id]);
    return rows.map(el);
  }

  async element(p: Principal, id: string, elementId: string, q: Sql = this.db): Promise<ElementRecord> {
    await this.require(p, id, 'view', q);
    const r = await q.get<ElRow>('SELECT * FROM elements WHERE id = ? AND workspace_id = ?', [elementId, id]);
    if (!r) throw new HttpError(404, 'not_found', `no element ${elementId} in workspace ${id}`);
    return el(r);
  }

  createElement(p: Principal, id: string, kind: ElementKind, data: unknown, result?: unknown): Promise<ElementRecord> {
    return this.write(async (tx) => {
      await this.require(p, id, 'edit', tx);
      const eid = newId('e'), by = p.user?.id ?? null;
      await tx.run('INSERT INTO elements (id, workspace_id, kind, data, result, version, created_by, updated_by, created, updated) VALUES (?, ?, ?, ?, ?, 1, ?, ?, ?, ?)',
        [eid, id, kind, JSON.stringify(data), result === undefined ? null : JSON.stringify(result), by, by, iso(), iso()]);
      const out = el((await tx.get<ElRow>('SELECT * FROM elements WHERE id = ?', [eid]))!);
      await this.event(tx, id, 'element.created', { element: out }, by);
      return out;
    });
  }

  /** Compare-and-set: refused with 409 and the current element when `version` is not the stored one. */
  updateElement(p: Principal, id: string, elementId: string, version: number, data: unknown, result?: unknown): Promise<ElementRecord> {
    return this.write(async (tx) => {
      const cur = await this.element(p, id, elementId, tx);
      await this.require(p, id, 'edit', tx);
      if (cur.version !== version) throw new HttpError(409, 'version_conflict', `element ${elementId} is at version ${cur.version}, not ${version}: reload and apply your change again`, { current: cur });
      const by = p.user?.id ?? null;
      await tx.run('UPDATE elements SET data = ?, result = ?, version = version + 1, updated_by = ?, updated = ? WHERE id = ? AND version = ?',
        [JSON.stringify(data), result === undefined ? null : JSON.stringify(result), by, iso(), elementId, version]);
      const out = el((await tx.get<ElRow>('SELECT * FROM elements WHERE id = ?', [elementId]))!);
      await this.event(tx, id, 'element.updated', { element: out }, by);
      return out;
    });
  }

  async deleteElement(p: Principal, id: string, elementId: string, version: number): Promise<void> {
    await this.write(async (tx) => {
      const cur = await this.element(p, id, elementId, tx);
      await this.require(p, id, 'edit', tx);
      if (cur.version !== version) throw new HttpError(409, 'version_conflict', `element ${elementId} is at version ${cur.version}, not ${version}`, { current: cur });
      await tx.run('DELETE FROM elements WHERE id = ?', [elementId]);
      await this.event(tx, id, 'element.deleted', { element: { id: elementId, version } }, p.user?.id ?? null);
    });
  }

  // --- share links

  createLink(p: Principal, id: string, scope: 'view' | 'edit', expiresInDays?: number): Promise<LinkRecord & { token: string }> {
    return this.write(async (tx) => {
      await this.require(p, id, 'owner', tx);
      if (!p.user) throw new HttpError(401, 'unauthorized', 'log in first');
      const token = newSecret('vl'), lid = newId('l');
      const expires = expiresInDays ? Date.now() + expiresInDays * 86400_000 : null;
      await tx.run('INSERT INTO share_links (id, workspace_id, token_hash, scope, created_by, created, expires) VALUES (?, ?, ?, ?, ?, ?, ?)',
        [lid, id, sha256(token), scope, p.user.id, iso(), expires]);
      return { ...(await this.link(lid, tx))!, token };
    });
  }

  private async link(lid: string, q: Sql): Promise<LinkRecord | undefined> {
    const r = await q.get<LinkRow>('SELECT * FROM share_links WHERE id = ?', [lid]);
    return r && linkRecord(r);
  }

  async links(p: Principal, id: string): Promise<LinkRecord[]> {
    await this.require(p, id, 'owner');
    return (await this.db.all<LinkRow>('SELECT * FROM share_links WHERE workspace_id = ? ORDER BY created', [id])).map(linkRecord);
  }

  /** Revoke a link; the members who joined through it go with it (one transaction, with their events). */
  async revokeLink(p: Principal, id: string, lid: string): Promise<void> {
    await this.write(async (tx) => {
      await this.require(p, id, 'owner', tx);
      if (!(await tx.run('UPDATE share_links SET revoked = 1 WHERE id = ? AND workspace_id = ?', [lid, id])).changes) throw new HttpError(404, 'not_found', `no link ${lid}`);
      await this.dropLinkMembers(tx, id, p.user?.id ?? null);
    });
  }

  /**
   * Delete the memberships of a workspace made through links that no longer work, with a member.removed event
   * each. They already count for nothing (MEMBER_HOLDS); this tells the clients, and lets the user join again.
   */
  private async dropLinkMembers(tx: Sql, id: string, by: string | null): Promise<void> {
    const gone = await tx.all<{ user_id: string; revoked: number | null }>(`SELECT m.user_id, l.revoked FROM workspace_members m ${MEMBER_JOIN}
      WHERE m.workspace_id = ? AND NOT ${MEMBER_HOLDS}`, [id, Date.now()]);
    for (const g of gone) {
      await tx.run('DELETE FROM workspace_members WHERE workspace_id = ? AND user_id = ?', [id, g.user_id]);
      await this.event(tx, id, 'member.removed', { user: g.user_id, reason: g.revoked ? 'link_revoked' : 'link_ended' }, by);
    }
  }

  /** The link a token names, when it is valid now (not revoked, not expired, its creator still able to share). */
  async resolveLink(token: string): Promise<LinkRecord | null> {
    if (typeof token !== 'string' || !token.startsWith('vl_')) return null;
    // A link never grants more than its creator has: only the owner (or an admin) can share (LINK_WORKS).
    const r = await this.db.get<LinkRow>(`SELECT l.* FROM share_links l JOIN workspaces lw ON lw.id = l.workspace_id JOIN users lc ON lc.id = l.created_by
      WHERE l.token_hash = ? AND ${LINK_WORKS}`, [sha256(token), Date.now()]);
    return r ? linkRecord(r) : null;
  }

  /** An edit link opened by a logged-in user makes them an editor of the workspace (while the link works). */
  async join(userId: string, link: LinkRecord): Promise<boolean> {
    if (link.scope !== 'edit') return false;
    return this.write(async (tx) => {
      await this.dropLinkMembers(tx, link.workspaceId, null); // a membership through an expired link gives way to this one
      const added = (await tx.run('INSERT INTO workspace_members (workspace_id, user_id, level, via_link, created) VALUES (?, ?, ?, ?, ?) ON CONFLICT DO NOTHING',
        [link.workspaceId, userId, 'edit', link.id, iso()])).changes > 0;
      if (added) await this.event(tx, link.workspaceId, 'member.joined', { user: userId }, userId);
      return added;
    });
  }

  /** Changes after `seq` (for one workspace, or all), oldest first. */
  async changesSince(seq: number, workspaceId?: string, limit = 1000): Promise<{ seq: number; workspaceId: string; event: Record<string, unknown> }[]> {
    const rows = workspaceId
      ? await this.db.all<{ seq: number; workspace_id: string; event: string }>('SELECT * FROM changes WHERE seq > ? AND workspace_id = ? ORDER BY seq LIMIT ?', [seq, workspaceId, limit])
      : await this.db.all<{ seq: number; workspace_id: string; event: string }>('SELECT * FROM changes WHERE seq > ? ORDER BY seq LIMIT ?', [seq, limit]);
    return rows.map((r) => ({ seq: Number(r.seq), workspaceId: r.workspace_id, event: JSON.parse(r.event) }));
  }

  async lastSeq(q: Sql = this.db): Promise<number> {
    return Number((await q.get<{ s: number }>('SELECT coalesce(max(seq), 0) AS s FROM changes'))!.s);
  }
}
