/**
 * The access database (`<storeDir>/access.sqlite`, WAL): users, sessions, API tokens, dataset rights,
 * workspaces and their elements, share links and the change feed. Migrations run in order at open; the
 * schema version is sqlite's user_version, so an older database is upgraded in place, inside one
 * transaction per step.
 */
import Database from 'better-sqlite3';
import fs from 'node:fs';
import path from 'node:path';

export const MIGRATIONS: string[] = [
  `CREATE TABLE users (
     id TEXT PRIMARY KEY,
     username TEXT NOT NULL UNIQUE COLLATE NOCASE,
     display_name TEXT NOT NULL,
     password_hash TEXT NOT NULL,
     role TEXT NOT NULL CHECK (role IN ('user','admin')),
     disabled INTEGER NOT NULL DEFAULT 0,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE TABLE sessions (
     id_hash TEXT PRIMARY KEY,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     csrf_token TEXT NOT NULL,
     created INTEGER NOT NULL,
     expires INTEGER NOT NULL,
     last_seen INTEGER NOT NULL
   );
   CREATE INDEX sessions_user ON sessions(user_id);
   CREATE TABLE api_tokens (
     id TEXT PRIMARY KEY,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     name TEXT NOT NULL,
     token_hash TEXT NOT NULL UNIQUE,
     created TEXT NOT NULL,
     expires INTEGER,
     last_used INTEGER
   );
   CREATE TABLE dataset_acl (
     dataset_id TEXT PRIMARY KEY,
     owner_id TEXT REFERENCES users(id) ON DELETE SET NULL,
     public INTEGER NOT NULL DEFAULT 0,
     updated TEXT NOT NULL
   );
   CREATE TABLE dataset_grants (
     dataset_id TEXT NOT NULL,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     level TEXT NOT NULL CHECK (level IN ('view','edit','admin')),
     granted_by TEXT,
     created TEXT NOT NULL,
     PRIMARY KEY (dataset_id, user_id)
   );
   CREATE TABLE workspaces (
     id TEXT PRIMARY KEY,
     owner_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     name TEXT NOT NULL,
     description TEXT NOT NULL DEFAULT '',
     render_config TEXT NOT NULL DEFAULT '{}',
     version INTEGER NOT NULL DEFAULT 1,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE INDEX workspaces_owner ON workspaces(owner_id);
   CREATE TABLE workspace_datasets (
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     dataset_id TEXT NOT NULL,
     PRIMARY KEY (workspace_id, dataset_id)
   );
   CREATE TABLE workspace_members (
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     level TEXT NOT NULL CHECK (level IN ('view','edit')),
     via_link TEXT,
     created TEXT NOT NULL,
     PRIMARY KEY (workspace_id, user_id)
   );
   CREATE TABLE elements (
     id TEXT PRIMARY KEY,
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     kind TEXT NOT NULL CHECK (kind IN ('annotation','measurement','selection','view')),
     data TEXT NOT NULL,
     version INTEGER NOT NULL DEFAULT 1,
     created_by TEXT,
     updated_by TEXT,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE INDEX elements_ws ON elements(workspace_id, kind);
   CREATE TABLE share_links (
     id TEXT PRIMARY KEY,
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     token_hash TEXT NOT NULL UNIQUE,
     scope TEXT NOT NULL CHECK (scope IN ('view','edit')),
     created_by TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     created TEXT NOT NULL,
     expires INTEGER,
     revoked INTEGER NOT NULL DEFAULT 0
   );
   CREATE TABLE changes (
     seq INTEGER PRIMARY KEY AUTOINCREMENT,
     workspace_id TEXT NOT NULL,
     event TEXT NOT NULL,
     created INTEGER NOT NULL
   );
   CREATE INDEX changes_ws ON changes(workspace_id, seq);`,
  // 2: derived values of elements (measurement results computed by the server).
  `ALTER TABLE elements ADD COLUMN result TEXT;`,
  // 3: failed logins, shared by every server process on the store (the rate limit).
  `CREATE TABLE login_failures (key TEXT NOT NULL, at INTEGER NOT NULL);
   CREATE INDEX login_failures_key ON login_failures(key, at);`,
  // 4: how each membership came about. workspace_members.via_link names the edit link a member joined by
  // (NULL: granted directly), and such a membership now ends with its link. Before, a later direct grant left
  // via_link set: a member.set event after the member's last member.joined makes it direct. Memberships
  // through links revoked before this version end now, as revoking does from now on.
  `UPDATE workspace_members SET via_link = NULL WHERE via_link IS NOT NULL AND EXISTS (
     SELECT 1 FROM changes c WHERE c.workspace_id = workspace_members.workspace_id
       AND json_extract(c.event, '$.type') = 'member.set' AND json_extract(c.event, '$.user') = workspace_members.user_id
       AND c.seq > coalesce((SELECT max(j.seq) FROM changes j WHERE j.workspace_id = workspace_members.workspace_id
         AND json_extract(j.event, '$.type') = 'member.joined' AND json_extract(j.event, '$.user') = workspace_members.user_id), 0));
   DELETE FROM workspace_members WHERE via_link IN (SELECT id FROM share_links WHERE revoked = 1);`,
  // 5: GeoJSON / KML files users upload as context layers of a workspace. The bytes live in this database
  // (at most 20 MB each): written in the same transaction as their row, gone with their workspace, and
  // backed up with the rest of the workspace.
  `CREATE TABLE context_files (
     id TEXT PRIMARY KEY,
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     name TEXT NOT NULL,
     kind TEXT NOT NULL CHECK (kind IN ('geojson','kml')),
     bytes INTEGER NOT NULL,
     features INTEGER NOT NULL,
     data BLOB NOT NULL,
     created_by TEXT,
     created TEXT NOT NULL
   );
   CREATE INDEX context_files_ws ON context_files(workspace_id, created);`,
];

export type AccessDb = Database.Database;

/** Open (creating the folder and file when missing) and migrate. */
export function openAccessDb(file: string): AccessDb {
  fs.mkdirSync(path.dirname(path.resolve(file)), { recursive: true });
  const db = new Database(file);
  db.pragma('journal_mode = WAL');
  // FULL: an acknowledged write survives a power cut, not only a process kill.
  db.pragma('synchronous = FULL');
  db.pragma('foreign_keys = ON');
  db.pragma('busy_timeout = 5000');
  migrate(db);
  return db;
}

/** Apply the missing migrations, each in its own write transaction (safe when several processes open the file at once). */
export function migrate(db: AccessDb): void {
  for (;;) {
    const done = db.transaction(() => {
      const current = db.pragma('user_version', { simple: true }) as number;
      if (current > MIGRATIONS.length) throw new Error(`access database has schema version ${current}, newer than this Vantage (${MIGRATIONS.length})`);
      if (current === MIGRATIONS.length) return true;
      db.exec(MIGRATIONS[current]);
      db.pragma(`user_version = ${current + 1}`);
      return false;
    }).immediate();
    if (done) return;
  }
}

const statements = new WeakMap<AccessDb, Map<string, Database.Statement>>();
/** A prepared statement, prepared once per database (the rights checks run on every tile request). */
export function stmt(db: AccessDb, sql: string): Database.Statement {
  let m = statements.get(db);
  if (!m) statements.set(db, (m = new Map()));
  let st = m.get(sql);
  if (!st) m.set(sql, (st = db.prepare(sql)));
  return st;
}
