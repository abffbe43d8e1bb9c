/**
 * @vantage/sql: one async SQL interface over sqlite (the embedded default: a file per component in the store
 * folder) and PostgreSQL (cluster mode: a schema per component in one database). See dialect.ts for the
 * portable-SQL rules and types.ts for the interface.
 */
import { isPostgresUrl } from './dialect.ts';
import { PostgresDb } from './postgres.ts';
import { SqliteDb } from './sqlite.ts';
import type { SqlDb } from './types.ts';

export type { Migration, Row, Sql, SqlDb, SqlValue } from './types.ts';
export { migrate, migrateSync, schemaVersion } from './migrate.ts';
export { insertMany, insertValuesSql } from './bulk.ts';
export { isPostgresUrl, isUniqueViolation, migrationSql, redactUrl, sqlErrorKind, toPostgresPlaceholders, type Dialect, type SqlErrorKind } from './dialect.ts';
export { PostgresDb } from './postgres.ts';
export { SqliteDb } from './sqlite.ts';

export interface OpenSqlOptions {
  /** PostgreSQL: the schema (created when missing) every pooled client has as search_path. Ignored by sqlite. */
  schema?: string;
  readonly?: boolean;
  /**
   * sqlite only: 'full' (default) makes an acknowledged write survive a power cut; 'normal' (WAL) survives
   * a process kill — what jobs.sqlite has always used (progress is written twice a second).
   */
  synchronous?: 'full' | 'normal';
}

/** A sqlite file path (created with its folder), or a postgres:// URL. */
export async function openSql(target: string, opts: OpenSqlOptions = {}): Promise<SqlDb> {
  if (typeof target !== 'string' || !target) throw new Error('database: a sqlite file path or a postgres:// URL is needed');
  if (isPostgresUrl(target)) return PostgresDb.open(target, opts);
  if (/^[a-z][a-z0-9+.-]*:\/\//i.test(target) && !target.startsWith('file://'))
    throw new Error(`database "${target.split('://')[0]}://…" is not supported: use a postgres:// URL or a sqlite file path`);
  return new SqliteDb(target.startsWith('file://') ? new URL(target).pathname : target, { readonly: opts.readonly, synchronous: opts.synchronous });
}

/** sqlite only, synchronous (the embedded default's synchronous constructors); pair with migrateSync. */
export function openSqliteSync(file: string, opts: Omit<OpenSqlOptions, 'schema'> = {}): SqliteDb {
  return new SqliteDb(file, { readonly: opts.readonly, synchronous: opts.synchronous });
}
