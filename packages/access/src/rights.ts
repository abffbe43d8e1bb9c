/**
 * Dataset rights: owner, grants (view < edit < admin) and the public flag. Admins see everything. A share
 * link gives view (or edit) on its workspace's datasets, but never more than its creator has now.
 * A dataset without an ACL row (e.g. ingested from the CLI without --owner/--public) is visible to admins only.
 */
import type { Sql } from '@vantage/sql';
import type { Principal } from './principal.ts';

export type Level = 'none' | 'view' | 'edit' | 'admin';
const RANK: Record<Level, number> = { none: 0, view: 1, edit: 2, admin: 3 };
export const atLeast = (have: Level, need: Level): boolean => RANK[have] >= RANK[need];
const min = (a: Level, b: Level): Level => (RANK[a] <= RANK[b] ? a : b);
const max = (a: Level, b: Level): Level => (RANK[a] >= RANK[b] ? a : b);

/** A dataset's level for a principal, and whether it is public (what shared caches may keep). */
export interface DatasetView { level: Level; public: boolean }

/**
 * A user's own level on a dataset (owner and admins: admin; grants; public: view), and its public flag. The
 * ACL row is read for admins too: the tile routes need the flag with the level, in the same one lookup.
 */
export async function userDatasetView(db: Sql, userId: string | null, role: 'user' | 'admin' | null, datasetId: string): Promise<DatasetView> {
  const acl = await db.get<{ owner_id: string | null; public: number }>('SELECT owner_id, public FROM dataset_acl WHERE dataset_id = ?', [datasetId]);
  const pub = !!acl?.public;
  if (role === 'admin') return { level: 'admin', public: pub };
  if (!acl) return { level: 'none', public: false };
  let level: Level = pub ? 'view' : 'none';
  if (!userId) return { level, public: pub };
  if (acl.owner_id === userId) return { level: 'admin', public: pub };
  const g = await db.get<{ level: Level }>('SELECT level FROM dataset_grants WHERE dataset_id = ? AND user_id = ?', [datasetId, userId]);
  if (g) level = max(level, g.level);
  return { level, public: pub };
}

/** A user's own level on a dataset. */
export async function userDatasetLevel(db: Sql, userId: string | null, role: 'user' | 'admin' | null, datasetId: string): Promise<Level> {
  return (await userDatasetView(db, userId, role, datasetId)).level;
}

/** What the principal may do with a dataset (its user's rights, or what a presented share link adds), and its public flag. */
export async function datasetView(db: Sql, p: Principal, datasetId: string): Promise<DatasetView> {
  const v = await userDatasetView(db, p.user?.id ?? null, p.user?.role ?? null, datasetId);
  if (p.link && v.level !== 'admin') {
    const inWs = await db.get('SELECT 1 FROM workspace_datasets WHERE workspace_id = ? AND dataset_id = ?', [p.link.workspaceId, datasetId]);
    if (inWs) {
      const creator = await db.get<{ id: string; role: 'user' | 'admin'; disabled: number }>('SELECT id, role, disabled FROM users WHERE id = ?', [p.link.createdBy]);
      if (creator && !creator.disabled) {
        // Links to datasets give viewing only (editing a workspace is not editing its datasets).
        v.level = max(v.level, min('view', await userDatasetLevel(db, creator.id, creator.role, datasetId)));
      }
    }
  }
  return v;
}

/** What the principal may do with a dataset: its user's rights, or what a presented share link adds. */
export async function datasetLevel(db: Sql, p: Principal, datasetId: string): Promise<Level> {
  return (await datasetView(db, p, datasetId)).level;
}

export async function canViewDataset(db: Sql, p: Principal, datasetId: string): Promise<boolean> {
  return atLeast(await datasetLevel(db, p, datasetId), 'view');
}
