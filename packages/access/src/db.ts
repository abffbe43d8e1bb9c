/**
 * The access database: users, sessions, API tokens, dataset rights, workspaces and their elements, share
 * links and the change feed. On sqlite (`<storeDir>/access.sqlite`, the embedded default) or PostgreSQL
 * (schema `access`) through @vantage/sql: one migration set for both, run in order at open (`migrate`:
 * sqlite's user_version stays the schema version, so existing files are upgraded in place). Step 1 is one
 * portable text that @vantage/sql's dialect translates (CITEXT names, BIGINT ms times, the feed's seq); where a
 * later step differs (JSON functions, bytea) it is written once per dialect; the service code is the same SQL
 * for both.
 */
import { isPostgresUrl, isUniqueViolation, migrate, openSql, type Migration, type Sql, type SqlDb } from '@vantage/sql';
import fs from 'node:fs';
import path from 'node:path';

/**
 * The steps as they shipped for sqlite (existing files ran them). Step 1 is one portable text (dialect.ts):
 * on PostgreSQL its INTEGER ms times are BIGINT, its INT32 flags and versions stay 4-byte integers, the
 * username is CITEXT (COLLATE NOCASE: unique and matched regardless of case) and the feed's seq is a plain
 * BIGINT key the writers take from `counters` (step 6); sqlite gets exactly the text it always had.
 * PostgreSQL has its own text where a later step differs.
 */
const SQLITE: string[] = [
  `CREATE TABLE users (
     id TEXT PRIMARY KEY,
     username TEXT NOT NULL UNIQUE COLLATE NOCASE,
     display_name TEXT NOT NULL,
     password_hash TEXT NOT NULL,
     role TEXT NOT NULL CHECK (role IN ('user','admin')),
     disabled INT32 NOT NULL DEFAULT 0,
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
     public INT32 NOT NULL DEFAULT 0,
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
     version INT32 NOT NULL DEFAULT 1,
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
     version INT32 NOT NULL DEFAULT 1,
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
     revoked INT32 NOT NULL DEFAULT 0
   );
   CREATE TABLE changes (
     seq /*sqlite:INTEGER PRIMARY KEY AUTOINCREMENT*//*postgres:BIGINT PRIMARY KEY*/,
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


const PG3 = `CREATE TABLE login_failures (key TEXT NOT NULL, at BIGINT NOT NULL);
   CREATE INDEX login_failures_key ON login_failures(key, at);`;

const PG4 = `UPDATE workspace_members SET via_link = NULL WHERE via_link IS NOT NULL AND EXISTS (
     SELECT 1 FROM changes c WHERE c.workspace_id = workspace_members.workspace_id
       AND (c.event::jsonb ->> 'type') = 'member.set' AND (c.event::jsonb ->> 'user') = workspace_members.user_id
       AND c.seq > coalesce((SELECT max(j.seq) FROM changes j WHERE j.workspace_id = workspace_members.workspace_id
         AND (j.event::jsonb ->> 'type') = 'member.joined' AND (j.event::jsonb ->> 'user') = workspace_members.user_id), 0));
   DELETE FROM workspace_members WHERE via_link IN (SELECT id FROM share_links WHERE revoked = 1);`;

const PG5 = SQLITE[4].replace('data BLOB NOT NULL', 'data BYTEA NOT NULL');

/**
 * 6: what lets several server processes share one database safely. `counters` row 'changes' is the feed's
 * last seq: a write takes it first (the row lock orders the writers of the feed, so on PostgreSQL seqs become
 * visible in commit order and a reader never skips one committed late; sqlite's writes are serial anyway) and
 * each event takes the next number. Row 'logins' serialises login reservations (count, then insert).
 * login_failures.attempt names an attempt's rows (it was sqlite's rowid).
 */
const STEP6: Migration = {
  sqlite: `CREATE TABLE counters (name TEXT PRIMARY KEY, value INTEGER NOT NULL);
   INSERT INTO counters (name, value) VALUES ('changes', max(coalesce((SELECT seq FROM sqlite_sequence WHERE name = 'changes'), 0), coalesce((SELECT max(seq) FROM changes), 0)));
   INSERT INTO counters (name, value) VALUES ('logins', 0);
   ALTER TABLE login_failures ADD COLUMN attempt TEXT;`,
  postgres: `CREATE TABLE counters (name TEXT PRIMARY KEY, value BIGINT NOT NULL);
   INSERT INTO counters (name, value) VALUES ('changes', coalesce((SELECT max(seq) FROM changes), 0));
   INSERT INTO counters (name, value) VALUES ('logins', 0);
   ALTER TABLE login_failures ADD COLUMN attempt TEXT;`,
};

export const MIGRATIONS: Migration[] = [
  SQLITE[0],
  SQLITE[1],
  { sqlite: SQLITE[2], postgres: PG3 },
  { sqlite: SQLITE[3], postgres: PG4 },
  { sqlite: SQLITE[4], postgres: PG5 },
  STEP6,
];

export type AccessDb = SqlDb;

export { isPostgresUrl, isUniqueViolation };

/**
 * Open (a sqlite file: creating its folder when missing; a postgres:// URL: schema `access`) and migrate;
 * given an open SqlDb, migrate that one.
 */
export async function openAccessDb(target: string | SqlDb): Promise<AccessDb> {
  if (typeof target !== 'string') {
    await migrate(target, 'access', MIGRATIONS);
    return target;
  }
  if (!isPostgresUrl(target)) fs.mkdirSync(path.dirname(path.resolve(target)), { recursive: true });
  const db = await openSql(target, { schema: 'access' });
  try {
    await migrate(db, 'access', MIGRATIONS);
  } catch (e) {
    await db.close();
    throw e;
  }
  return db;
}


/**
 * A SqlDb usable before the database is open: each call waits for `opened` (and fails as it did). Once it is
 * open the calls go straight to it, without the extra await (the rights check of every tile request).
 */
/**
 * A write transaction that orders itself behind the others by the row lock its first statement takes (the
 * `counters` rows of step 6), then reads what they committed: on PostgreSQL at READ COMMITTED (each statement
 * sees the latest commits; the default SERIALIZABLE would abort every writer but one on that hot row and retry
 * them), on sqlite its BEGIN IMMEDIATE transaction (one writer at a time anyway). The same SQL either way.
 */
export function lockingTransaction<T>(db: SqlDb, fn: (tx: Sql) => Promise<T>): Promise<T> {
  const at = (db as SqlDb & { transactionAt?: TransactionAt }).transactionAt;
  return at ? at.call(db, 'READ COMMITTED', fn) as Promise<T> : db.transaction(fn);
}
type TransactionAt = <T>(isolation: 'SERIALIZABLE' | 'READ COMMITTED', fn: (tx: Sql) => Promise<T>) => Promise<T>;

export function deferredDb(opened: Promise<SqlDb>, target: string): SqlDb {
  let real: SqlDb | null = null;
  const dialect: SqlDb['dialect'] = isPostgresUrl(target) ? 'postgres' : 'sqlite';
  const d: SqlDb = {
    dialect,
    target,
    get: async (sql, params) => (real ?? await opened).get(sql, params),
    all: async (sql, params) => (real ?? await opened).all(sql, params),
    run: async (sql, params) => (real ?? await opened).run(sql, params),
    exec: async (sql) => (real ?? await opened).exec(sql),
    transaction: async (fn) => (real ?? await opened).transaction(fn),
    // What lockingTransaction asks of a PostgreSQL database (sqlite's has none: its plain transaction).
    transactionAt: async (isolation: 'SERIALIZABLE' | 'READ COMMITTED', fn: (tx: Sql) => Promise<unknown>) => {
      const db = (real ?? await opened) as SqlDb & { transactionAt?: TransactionAt };
      return db.transactionAt ? db.transactionAt(isolation, fn) : db.transaction(fn);
    },
    close: async () => { await (real ?? await opened).close(); },
  } as SqlDb;
  opened.then((db) => {
    real = db;
    const m = d as unknown as Record<string, unknown>;
    m.get = db.get.bind(db); m.all = db.all.bind(db); m.run = db.run.bind(db); m.exec = db.exec.bind(db);
    m.transaction = db.transaction.bind(db); m.close = db.close.bind(db);
    const at = (db as SqlDb & { transactionAt?: TransactionAt }).transactionAt;
    m.transactionAt = at ? at.bind(db) : (_i: string, fn: (tx: Sql) => Promise<unknown>) => db.transaction(fn);
  }, () => { /* every call reports it */ });
  return d;
}
