/**
 * The PostgreSQL driver: a `pg` Pool whose every client has `search_path` = the component's schema (created
 * when missing), `?` placeholders translated by dialect.ts, BIGINT/NUMERIC parsed to JS numbers (refusing
 * past 2^53), bytea as Buffer. A transaction runs on one pooled client at SERIALIZABLE — the same guarantee
 * as sqlite's BEGIN IMMEDIATE, so read-modify-write code behaves alike on both — and is retried when
 * PostgreSQL reports a serialization failure (40001) or a deadlock (40P01).
 */
import pg from 'pg';
import { bindValue, parseCount, redactUrl, sqlError, toPostgresPlaceholders } from './dialect.ts';
import { scopedSql } from './scoped.ts';
import type { Row, Sql, SqlDb, SqlValue } from './types.ts';

const INT8 = 20;
const NUMERIC = 1700;
/** Attempts of a transaction that keeps conflicting; the backoff grows with each (a few ms to ~1 s in all). */
const TX_ATTEMPTS = 12;
const RETRYABLE = new Set(['40001', '40P01']);

const types = {
  getTypeParser(oid: number, format?: 'text' | 'binary') {
    if (oid === INT8 || oid === NUMERIC) return (v: string) => parseCount(v);
    return pg.types.getTypeParser(oid, format as 'text');
  },
};

/** Translations of statement texts, kept (a program has a bounded set of them). */
const translated = new Map<string, string>();
function pgText(sql: string): string {
  let t = translated.get(sql);
  if (t === undefined) {
    t = toPostgresPlaceholders(sql).text;
    if (translated.size > 5000) translated.clear();
    translated.set(sql, t);
  }
  return t;
}

const schemaName = (s: string): string => {
  if (!/^[a-z_][a-z0-9_]{0,62}$/.test(s)) throw new Error(`schema "${s}" is not valid: lower-case letters, digits and _ only`);
  return s;
};

type Queryable = Pick<pg.PoolClient, 'query'>;

export class PostgresDb implements SqlDb {
  readonly dialect = 'postgres' as const;
  readonly target: string;
  readonly schema: string;
  private readonly pool: pg.Pool;
  private readonly secret: string;

  private constructor(url: string, schema: string, readonly: boolean) {
    this.schema = schemaName(schema);
    this.target = redactUrl(url) + (schema === 'public' ? '' : ` (schema ${schema})`);
    let password = '';
    try {
      password = decodeURIComponent(new URL(url).password);
    } catch {
      throw new Error(`database URL ${redactUrl(url)} is not a valid postgres:// URL`);
    }
    this.secret = password;
    const options = `-c search_path=${this.schema}${readonly ? ' -c default_transaction_read_only=on' : ''}`;
    this.pool = new pg.Pool({ connectionString: url, options, types, max: Number(process.env.VANTAGE_DB_POOL) || 10, connectionTimeoutMillis: 10_000 });
    // An idle client whose server went away: the pool drops it; the next query reconnects (or fails, named).
    this.pool.on('error', () => undefined);
  }

  static async open(url: string, opts: { schema?: string; readonly?: boolean } = {}): Promise<PostgresDb> {
    const db = new PostgresDb(url, opts.schema ?? 'public', !!opts.readonly);
    try {
      if (!opts.readonly && db.schema !== 'public') {
        try {
          await db.pool.query(`CREATE SCHEMA IF NOT EXISTS ${db.schema}`);
        } catch (e) {
          // Two processes creating it at the same moment: one gets a unique violation; the schema is there.
          if ((e as { code?: string }).code !== '23505') throw e;
        }
      } else await db.pool.query('SELECT 1');
    } catch (e) {
      await db.pool.end().catch(() => undefined);
      throw db.error(e, null);
    }
    return db;
  }

  private error(e: unknown, sql: string | null): Error {
    return sqlError(e, sql, this.target, this.secret || undefined);
  }

  private async q(c: Queryable, sql: string, params?: readonly SqlValue[]): Promise<pg.QueryResult> {
    try {
      return await c.query(pgText(sql), params ? params.map((v) => bindValue(v, 'postgres')) : []);
    } catch (e) {
      throw this.error(e, sql);
    }
  }

  private on(c: Queryable): Sql {
    return {
      dialect: 'postgres',
      get: async <T>(sql: string, params?: readonly SqlValue[]) => (await this.q(c, sql, params)).rows[0] as T | undefined,
      all: async <T>(sql: string, params?: readonly SqlValue[]) => (await this.q(c, sql, params)).rows as T[],
      run: async (sql: string, params?: readonly SqlValue[]) => ({ changes: (await this.q(c, sql, params)).rowCount ?? 0 }),
      exec: async (sql: string) => {
        try {
          await c.query(sql);
        } catch (e) {
          throw this.error(e, sql);
        }
      },
    };
  }
  private readonly d = this.on({ query: (text: string, values?: unknown[]) => this.pool.query(text, values) } as Queryable);

  get<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T | undefined> {
    return this.d.get<T>(sql, params);
  }
  all<T = Row>(sql: string, params?: readonly SqlValue[]): Promise<T[]> {
    return this.d.all<T>(sql, params);
  }
  run(sql: string, params?: readonly SqlValue[]): Promise<{ changes: number }> {
    return this.d.run(sql, params);
  }
  exec(sql: string): Promise<void> {
    return this.d.exec(sql);
  }

  transaction<T>(fn: (tx: Sql) => Promise<T>): Promise<T> {
    return this.transactionAt('SERIALIZABLE', fn);
  }

  /**
   * One transaction on one pooled client at the given isolation. READ COMMITTED is what migrate needs: after
   * waiting on the advisory lock, each statement must see what the lock's previous holder committed.
   */
  async transactionAt<T>(isolation: 'SERIALIZABLE' | 'READ COMMITTED', fn: (tx: Sql) => Promise<T>): Promise<T> {
    for (let attempt = 1; ; attempt++) {
      let client: pg.PoolClient;
      try {
        client = await this.pool.connect();
      } catch (e) {
        throw this.error(e, null);
      }
      let done = false;
      const inner = this.on(client);
      const tx = scopedSql(inner, () => done, this.target);
      let broken = false;
      try {
        await inner.exec(`BEGIN ISOLATION LEVEL ${isolation}`);
        const result = await fn(tx);
        await inner.exec('COMMIT');
        return result;
      } catch (e) {
        await client.query('ROLLBACK').catch(() => (broken = true));
        const code = (e as { code?: string }).code;
        if (code && RETRYABLE.has(code) && attempt < TX_ATTEMPTS) {
          await new Promise((r) => setTimeout(r, Math.random() * 5 * 2 ** Math.min(attempt, 7)));
          continue;
        }
        throw e;
      } finally {
        done = true;
        client.release(broken);
      }
    }
  }

  async close(): Promise<void> {
    await this.pool.end();
  }
}
