/**
 * The sqlite driver: better-sqlite3, opened as the access database has always been (WAL, synchronous FULL,
 * foreign keys, busy_timeout 5000), prepared statements cached per text. better-sqlite3 is synchronous, so a
 * call outside a transaction runs at once; a transaction is BEGIN IMMEDIATE on the one connection, and since
 * its callback is async, every other call on this SqlDb waits until it commits or rolls back — otherwise
 * their statements would land inside it. The wait is shared by every SqliteDb of this process on the same
 * file: a second connection's BEGIN IMMEDIATE would otherwise sleep in busy_timeout on the one thread that the
 * first connection needs to finish its transaction (a 5 s freeze, then SQLITE_BUSY). Other processes wait
 * through busy_timeout, as before.
 */
import { AsyncLocalStorage } from 'node:async_hooks';
import fs from 'node:fs';
import path from 'node:path';
import Database from 'better-sqlite3';
import { bindValue, sqlError } from './dialect.ts';
import { scopedSql } from './scoped.ts';
import type { Row, Sql, SqlDb, SqlValue } from './types.ts';

/** Statements kept prepared per connection; past this the oldest is dropped (a program has a few hundred). */
const STATEMENT_CACHE = 1000;

interface FileLock {
  gate: Promise<void> | null;
  token: object | null;
  users: number;
}

const bind = (params: readonly SqlValue[] | undefined): unknown[] => (params ? params.map((v) => bindValue(v, 'sqlite')) : []);

export class SqliteDb implements SqlDb {
  readonly dialect = 'sqlite' as const;
  readonly target: string;
  /** The connection itself, for code that still needs better-sqlite3 directly (sync paths of the embedded default). */
  readonly raw: Database.Database;
  private readonly statements = new Map<string, Database.Statement>();
  /** Per file in this process: the running transaction, what other calls wait for. */
  private static readonly locks = new Map<string, FileLock>();
  private static readonly inTx = new AsyncLocalStorage<object>();
  private readonly lock: FileLock;
  private closed = false;

  constructor(file: string, opts: { readonly?: boolean; synchronous?: 'full' | 'normal' } = {}) {
    this.target = path.resolve(file);
    if (!opts.readonly) fs.mkdirSync(path.dirname(this.target), { recursive: true });
    try {
      this.raw = new Database(this.target, opts.readonly ? { readonly: true, fileMustExist: true } : {});
      if (!opts.readonly) {
        this.raw.pragma('journal_mode = WAL');
        // FULL: an acknowledged write survives a power cut, not only a process kill.
        this.raw.pragma(opts.synchronous === 'normal' ? 'synchronous = NORMAL' : 'synchronous = FULL');
      }
      this.raw.pragma('foreign_keys = ON');
      this.raw.pragma('busy_timeout = 5000');
    } catch (e) {
      throw sqlError(e, null, this.target);
    }
    let lock = SqliteDb.locks.get(this.target);
    if (!lock) SqliteDb.locks.set(this.target, (lock = { gate: null, token: null, users: 0 }));
    lock.users++;
    this.lock = lock;
  }

  private stmt(sql: string): Database.Statement {
    let st = this.statements.get(sql);
    if (st) return st;
    if (this.closed) throw new Error(`database ${this.target} is closed`);
    st = this.raw.prepare(sql);
    if (this.statements.size >= STATEMENT_CACHE) this.statements.delete(this.statements.keys().next().value as string);
    this.statements.set(sql, st);
    return st;
  }

  /** Runs one statement now, errors naming it and the file. */
  private now<T>(sql: string, fn: () => T): T {
    try {
      return fn();
    } catch (e) {
      throw sqlError(e, sql, this.target);
    }
  }

  /** Waits for a running transaction of another caller; a call from inside it on the db (not its tx) would wait forever. */
  private async turn(): Promise<void> {
    while (this.lock.gate) {
      if (this.lock.token && SqliteDb.inTx.getStore() === this.lock.token)
        throw new Error(`a call on the database ${this.target} inside its own transaction would wait for itself: use the Sql the transaction callback gets`);
      await this.lock.gate;
    }
  }

  private direct(): Sql {
    return {
      dialect: 'sqlite',
      get: async <T>(sql: string, params?: readonly SqlValue[]) => this.now(sql, () => this.stmt(sql).get(...bind(params)) as T | undefined),
      all: async <T>(sql: string, params?: readonly SqlValue[]) => this.now(sql, () => this.stmt(sql).all(...bind(params)) as T[]),
      run: async (sql: string, params?: readonly SqlValue[]) => this.now(sql, () => ({ changes: this.stmt(sql).run(...bind(params)).changes })),
      exec: async (sql: string) => this.now(sql, () => void this.raw.exec(sql)),
    };
  }
  private readonly d = this.direct();

  async get<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T | undefined> {
    if (this.lock.gate) await this.turn();
    return this.d.get<T>(sql, params);
  }
  async all<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T[]> {
    if (this.lock.gate) await this.turn();
    return this.d.all<T>(sql, params);
  }
  async run(sql: string, params?: readonly SqlValue[]): Promise<{ changes: number }> {
    if (this.lock.gate) await this.turn();
    return this.d.run(sql, params);
  }
  async exec(sql: string): Promise<void> {
    if (this.lock.gate) await this.turn();
    return this.d.exec(sql);
  }

  async transaction<T>(fn: (tx: Sql) => Promise<T>): Promise<T> {
    // No await between seeing the gate open and closing it: two transactions must not both pass.
    while (this.lock.gate) await this.turn();
    let open!: () => void;
    this.lock.gate = new Promise<void>((r) => (open = r));
    const token = {};
    this.lock.token = token;
    let done = false;
    const tx = scopedSql(this.d, () => done, this.target);
    try {
      this.now('BEGIN IMMEDIATE', () => this.raw.exec('BEGIN IMMEDIATE'));
      let result: T;
      try {
        result = await SqliteDb.inTx.run(token, () => fn(tx));
        this.now('COMMIT', () => this.raw.exec('COMMIT'));
      } catch (e) {
        if (this.raw.inTransaction) this.raw.exec('ROLLBACK');
        throw e;
      }
      return result;
    } finally {
      done = true;
      this.lock.token = null;
      this.lock.gate = null;
      open();
    }
  }

  async close(): Promise<void> {
    if (this.lock.gate) await this.turn();
    if (this.closed) return;
    this.closed = true;
    if (--this.lock.users === 0) SqliteDb.locks.delete(this.target);
    this.statements.clear();
    this.raw.close();
  }
}
