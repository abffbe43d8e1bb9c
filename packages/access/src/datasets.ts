/** Dataset rights: owner, public flag and per-user grants (view / edit / admin). */
import { stmt, type AccessDb } from './db.ts';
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

  /** Whether anyone may view the dataset (one indexed lookup: asked on every tile request). */
  isPublic(datasetId: string): boolean {
    return !!(stmt(this.db, 'SELECT public FROM dataset_acl WHERE dataset_id = ?').pluck().get(datasetId) as number | undefined);
  }

  acl(datasetId: string): DatasetAcl {
    const r = this.db.prepare('SELECT a.owner_id, a.public, u.username FROM dataset_acl a LEFT JOIN users u ON u.id = a.owner_id WHERE a.dataset_id = ?')
      .get(datasetId) as { owner_id: string | null; public: number; username: string | null } | undefined;
    const grants = (this.db.prepare(`SELECT g.user_id, g.level, u.username FROM dataset_grants g LEFT JOIN users u ON u.id = g.user_id
      WHERE g.dataset_id = ? ORDER BY g.user_id`).all(datasetId) as { user_id: string; level: GrantLevel; username: string | null }[])
      .map((g) => ({ user: g.user_id, username: g.username, level: g.level }));
    return { dataset: datasetId, owner: r?.owner_id ?? null, ownerName: r?.username ?? null, public: !!r?.public, grants };
  }

  /** Set the owner and/or the public flag (creating the ACL row). */
  set(datasetId: string, o: { owner?: string | null; public?: boolean }): DatasetAcl {
    this.db.transaction(() => {
      const cur = this.acl(datasetId);
      if (o.owner && !this.db.prepare('SELECT 1 FROM users WHERE id = ? AND disabled = 0').get(o.owner)) throw new HttpError(404, 'not_found', `no user ${o.owner}`);
      this.db.prepare(`INSERT INTO dataset_acl (dataset_id, owner_id, public, updated) VALUES (?, ?, ?, ?)
        ON CONFLICT(dataset_id) DO UPDATE SET owner_id = excluded.owner_id, public = excluded.public, updated = excluded.updated`)
        .run(datasetId, o.owner !== undefined ? o.owner : cur.owner, (o.public ?? cur.public) ? 1 : 0, new Date().toISOString());
    })();
    return this.acl(datasetId);
  }

  grant(datasetId: string, userId: string, level: GrantLevel, by: string | null): DatasetAcl {
    if (!this.db.prepare('SELECT 1 FROM users WHERE id = ? AND disabled = 0').get(userId)) throw new HttpError(404, 'not_found', `no user ${userId}`);
    this.db.transaction(() => {
      this.db.prepare(`INSERT INTO dataset_acl (dataset_id, owner_id, public, updated) VALUES (?, NULL, 0, ?) ON CONFLICT(dataset_id) DO NOTHING`).run(datasetId, new Date().toISOString());
      this.db.prepare(`INSERT INTO dataset_grants (dataset_id, user_id, level, granted_by, created) VALUES (?, ?, ?, ?, ?)
        ON CONFLICT(dataset_id, user_id) DO UPDATE SET level = excluded.level, granted_by = excluded.granted_by`)
        .run(datasetId, userId, level, by, new Date().toISOString());
    })();
    return this.acl(datasetId);
  }

  revoke(datasetId: string, userId: string): DatasetAcl {
    this.db.prepare('DELETE FROM dataset_grants WHERE dataset_id = ? AND user_id = ?').run(datasetId, userId);
    return this.acl(datasetId);
  }

  /** Forget a deleted dataset's rights. */
  forget(datasetId: string): void {
    this.db.transaction(() => {
      this.db.prepare('DELETE FROM dataset_grants WHERE dataset_id = ?').run(datasetId);
      this.db.prepare('DELETE FROM dataset_acl WHERE dataset_id = ?').run(datasetId);
    })();
  }
}
