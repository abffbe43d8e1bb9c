/**
 * Migrations: the steps of a component, applied in order, each in its own transaction.
 * - sqlite (one file per component): the version is the file's `user_version`, exactly as access.sqlite,
 *   jobs.sqlite, uploads.sqlite and catalog.sqlite have always kept it, so users' existing files carry on.
 *   BEGIN IMMEDIATE makes processes opening the file at once take turns.
 * - PostgreSQL (one schema per component): the table `vantage_migrations(component, version)` in the schema,
 *   read and written under `pg_advisory_xact_lock`, so several processes starting together migrate once.
 */
import { migrationSql } from './dialect.ts';
import { PostgresDb } from './postgres.ts';
import type { SqliteDb } from './sqlite.ts';
import type { Migration, Sql, SqlDb } from './types.ts';

const newer = (db: SqlDb, component: string, current: number, known: number): Error =>
  new Error(`${component} database ${db.target} has schema version ${current}, newer than this Vantage knows (${known}): upgrade Vantage, or use a copy of the data made by this version`);

export async function migrate(db: SqlDb, component: string, steps: Migration[]): Promise<void> {
  if (db.dialect === 'sqlite') return migrateSqlite(db, component, steps);
  if (!(db instanceof PostgresDb)) throw new Error(`migrate: ${db.target} is not a database opened by openSql`);
  return migratePostgres(db, component, steps);
}

async function migrateSqlite(db: SqlDb, component: string, steps: Migration[]): Promise<void> {
  for (;;) {
    const done = await db.transaction(async (tx) => {
      const current = Number((await tx.get<{ user_version: number }>('PRAGMA user_version'))?.user_version ?? 0);
      if (current > steps.length) throw newer(db, component, current, steps.length);
      if (current === steps.length) return true;
      await tx.exec(migrationSql(steps[current], 'sqlite', `${component} migration ${current + 1}`));
      await tx.exec(`PRAGMA user_version = ${current + 1}`);
      return false;
    });
    if (done) return;
  }
}

async function version(tx: Sql, component: string): Promise<number> {
  const row = await tx.get<{ version: number }>('SELECT version FROM vantage_migrations WHERE component = ?', [component]);
  return row ? Number(row.version) : 0;
}

async function migratePostgres(db: PostgresDb, component: string, steps: Migration[]): Promise<void> {
  for (;;) {
    const done = await db.transactionAt('READ COMMITTED', async (tx) => {
      // One lock per schema: it also covers creating the table itself.
      await tx.get("SELECT pg_advisory_xact_lock(hashtext('vantage_migrations:' || current_schema()))");
      await tx.exec('CREATE TABLE IF NOT EXISTS vantage_migrations (component TEXT PRIMARY KEY, version BIGINT NOT NULL)');
      const current = await version(tx, component);
      if (current > steps.length) throw newer(db, component, current, steps.length);
      if (current === steps.length) return true;
      await tx.exec(migrationSql(steps[current], 'postgres', `${component} migration ${current + 1}`));
      await tx.run(
        'INSERT INTO vantage_migrations (component, version) VALUES (?, ?) ON CONFLICT (component) DO UPDATE SET version = excluded.version',
        [component, current + 1],
      );
      return false;
    });
    if (done) return;
  }
}

/** The schema version a component's database is at (0: none applied). */
export async function schemaVersion(db: SqlDb, component: string): Promise<number> {
  if (db.dialect === 'sqlite') return Number((await db.get<{ user_version: number }>('PRAGMA user_version'))?.user_version ?? 0);
  const has = await db.get("SELECT 1 AS x FROM information_schema.tables WHERE table_schema = current_schema() AND table_name = 'vantage_migrations'");
  return has ? version(db, component) : 0;
}

/**
 * sqlite only, synchronous: for the embedded default's synchronous constructors (Store.open, createServer's
 * parts), which open their file without awaiting. The same steps and user_version as `migrate`.
 */
export function migrateSync(db: SqliteDb, component: string, steps: Migration[]): void {
  const raw = db.raw;
  for (;;) {
    const done = raw.transaction(() => {
      const current = raw.pragma('user_version', { simple: true }) as number;
      if (current > steps.length) throw newer(db, component, current, steps.length);
      if (current === steps.length) return true;
      raw.exec(migrationSql(steps[current], 'sqlite', `${component} migration ${current + 1}`));
      raw.pragma(`user_version = ${current + 1}`);
      return false;
    }).immediate();
    if (done) return;
  }
}
