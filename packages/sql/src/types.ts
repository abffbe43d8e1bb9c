/**
 * One SQL interface over both databases: sqlite (better-sqlite3, the embedded default) and PostgreSQL (pg).
 * Callers write the common subset with `?` placeholders; what differs between the two is handled in
 * `dialect.ts` and nowhere else.
 */
export type SqlValue = string | number | bigint | boolean | null | Uint8Array;
export type Row = Record<string, unknown>;

/** A connection, or the transaction a callback of `transaction` gets. */
export interface Sql {
  readonly dialect: 'sqlite' | 'postgres';
  get<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T | undefined>;
  all<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T[]>;
  run(sql: string, params?: readonly SqlValue[]): Promise<{ changes: number }>;
  /** Several statements, no parameters (schemas, migrations). */
  exec(sql: string): Promise<void>;
}

export interface SqlDb extends Sql {
  /** What it was opened on: a sqlite file path, or the postgres:// URL without its password. */
  readonly target: string;
  /**
   * Runs `fn` in one transaction: committed when it resolves, rolled back when it throws. sqlite: BEGIN
   * IMMEDIATE, and every other call on this SqlDb waits meanwhile (one connection); PostgreSQL: one pooled
   * client, retried on a serialization failure or deadlock.
   */
  transaction<T>(fn: (tx: Sql) => Promise<T>): Promise<T>;
  close(): Promise<void>;
}

/** A migration step: portable SQL, or one text per dialect where they must differ. */
export type Migration = string | { sqlite: string; postgres: string };
