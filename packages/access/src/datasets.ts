/** Dataset rights: owner, public flag and per-user grants (view / edit / admin). */
import type { Sql } from '@vantage/sql';
import type { AccessDb } from './db.ts';
import { HttpError } from './errors.ts';

export type GrantLevel = 'view' | 'edit' | 'admin';

export interface DatasetAcl {
  dataset: string;
  owner: string | null;
  /** The owner's and the grantees' usernames, for people who manage the rights (ids mean nothing to them). */
  ownerName: string | null;
  public: boolean;
  grants: { user: string; username: string | null; level: GrantLevel }[];
}

export class DatasetRights {
  constructor(private readonly db: AccessDb) {}

  /** Whether anyone may view the dataset (one indexed lookup). */
  async isPublic(datasetId: string): Promise<boolean> {
    return !!(await this.db.get<{ public: number }>('SELECT public FROM dataset_acl WHERE dataset_id = ?', [datasetId]))?.public;
  }

  async acl(datasetId: string, q: Sql = this.db): Promise<DatasetAcl> {
    const r = await q.get<{ owner_id: string | null; public: number; username: string | null }>(
      'SELECT a.owner_id, a.public, u.username FROM dataset_acl a LEFT JOIN users u ON u.id = a.owner_id WHERE a.dataset_id = ?', [datasetId]);
    const grants = (await q.all<{ user_id: string; level: GrantLevel; username: string | null }>(`SELECT g.user_id, g.level, u.username FROM dataset_grants g LEFT JOIN users u ON u.id = g.user_id
      WHERE g.dataset_id = ? ORDER BY g.user_id`, [datasetId]))
      .map((g) => ({ user: g.user_id, username: g.username, level: g.level }));
    return { dataset: datasetId, owner: r?.owner_id ?? null, ownerName: r?.username ?? null, public: !!r?.public, grants };
  }

  /** Set the owner and/or the public flag (creating the ACL row). */
  async set(datasetId: string, o: { owner?: string | null; public?: boolean }): Promise<DatasetAcl> {
    await this.db.transaction(async (tx) => {
      const cur = await this.acl(datasetId, tx);
      if (o.owner && !(await tx.get('SELECT 1 FROM users WHERE id = ? AND disabled = 0', [o.owner]))) throw new HttpError(404, 'not_found', `no user ${o.owner}`);
      await tx.run(`INSERT INTO dataset_acl (dataset_id, owner_id, public, updated) VALUES (?, ?, ?, ?)
        ON CONFLICT(dataset_id) DO UPDATE SET owner_id = excluded.owner_id, public = excluded.public, updated = excluded.updated`,
        [datasetId, o.owner !== undefined ? o.owner : cur.owner, (o.public ?? cur.public) ? 1 : 0, new Date().toISOString()]);
    });
    return this.acl(datasetId);
  }

  async grant(datasetId: string, userId: string, level: GrantLevel, by: string | null): Promise<DatasetAcl> {
    if (!(await this.db.get('SELECT 1 FROM users WHERE id = ? AND disabled = 0', [userId]))) throw new HttpError(404, 'not_found', `no user ${userId}`);
    await this.db.transaction(async (tx) => {
      await tx.run('INSERT INTO dataset_acl (dataset_id, owner_id, public, updated) VALUES (?, NULL, 0, ?) ON CONFLICT(dataset_id) DO NOTHING', [datasetId, new Date().toISOString()]);
      await tx.run(`INSERT INTO dataset_grants (dataset_id, user_id, level, granted_by, created) VALUES (?, ?, ?, ?, ?)
        ON CONFLICT(dataset_id, user_id) DO UPDATE SET level = excluded.level, granted_by = excluded.granted_by`,
        [datasetId, userId, level, by, new Date().toISOString()]);
    });
    return this.acl(datasetId);
  }

  async revoke(datasetId: string, userId: string): Promise<DatasetAcl> {
    await this.db.run('DELETE FROM dataset_grants WHERE dataset_id = ? AND user_id = ?', [datasetId, userId]);
    return this.acl(datasetId);
  }

  /** Forget a deleted dataset's rights. */
  async forget(datasetId: string): Promise<void> {
    await this.db.transaction(async (tx) => {
      await tx.run('DELETE FROM dataset_grants WHERE dataset_id = ?', [datasetId]);
      await tx.run('DELETE FROM dataset_acl WHERE dataset_id = ?', [datasetId]);
    });
  }
}
