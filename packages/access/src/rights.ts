/**
 * Dataset rights: owner, grants (view < edit < admin) and the public flag. Admins see everything. A share
 * link gives view (or edit) on its workspace's datasets, but never more than its creator has now.
 * A dataset without an ACL row (e.g. ingested from the CLI without --owner/--public) is visible to admins only.
 */
import { stmt, type AccessDb } from './db.ts';
import type { Principal } from './principal.ts';

export type Level = 'none' | 'view' | 'edit' | 'admin';
const RANK: Record<Level, number> = { none: 0, view: 1, edit: 2, admin: 3 };
export const atLeast = (have: Level, need: Level): boolean => RANK[have] >= RANK[need];
const min = (a: Level, b: Level): Level => (RANK[a] <= RANK[b] ? a : b);
const max = (a: Level, b: Level): Level => (RANK[a] >= RANK[b] ? a : b);

/** A user's own level on a dataset (owner and admins: admin; grants; public: view). */
export function userDatasetLevel(db: AccessDb, userId: string | null, role: 'user' | 'admin' | null, datasetId: string): Level {
  if (role === 'admin') return 'admin';
  const acl = stmt(db, 'SELECT owner_id, public FROM dataset_acl WHERE dataset_id = ?').get(datasetId) as { owner_id: string | null; public: number } | undefined;
  if (!acl) return 'none';
  let level: Level = acl.public ? 'view' : 'none';
  if (!userId) return level;
  if (acl.owner_id === userId) return 'admin';
  const g = stmt(db, 'SELECT level FROM dataset_grants WHERE dataset_id = ? AND user_id = ?').get(datasetId, userId) as { level: Level } | undefined;
  if (g) level = max(level, g.level);
  return level;
}

/** What the principal may do with a dataset: its user's rights, or what a presented share link adds. */
export function datasetLevel(db: AccessDb, p: Principal, datasetId: string): Level {
  let level = userDatasetLevel(db, p.user?.id ?? null, p.user?.role ?? null, datasetId);
  if (p.link && level !== 'admin') {
    const inWs = stmt(db, 'SELECT 1 FROM workspace_datasets WHERE workspace_id = ? AND dataset_id = ?').get(p.link.workspaceId, datasetId);
    if (inWs) {
      const creator = stmt(db, 'SELECT id, role, disabled FROM users WHERE id = ?').get(p.link.createdBy) as { id: string; role: 'user' | 'admin'; disabled: number } | undefined;
      if (creator && !creator.disabled) {
        // Links to datasets give viewing only (editing a workspace is not editing its datasets).
        level = max(level, min('view', userDatasetLevel(db, creator.id, creator.role, datasetId)));
      }
    }
  }
  return level;
}

export function canViewDataset(db: AccessDb, p: Principal, datasetId: string): boolean {
  return atLeast(datasetLevel(db, p, datasetId), 'view');
}
