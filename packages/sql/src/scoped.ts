import type { Sql, SqlValue } from './types.ts';

/** The Sql a transaction callback gets: refused once the transaction has ended (a late call would run outside it). */
export function scopedSql(inner: Sql, ended: () => boolean, target: string): Sql {
  const check = () => {
    if (ended()) throw new Error(`transaction on ${target} has ended; its Sql cannot be used after it`);
  };
  return {
    dialect: inner.dialect,
    get: async <T>(sql: string, params?: readonly SqlValue[]) => (check(), inner.get<T>(sql, params)),
    all: async <T>(sql: string, params?: readonly SqlValue[]) => (check(), inner.all<T>(sql, params)),
    run: async (sql: string, params?: readonly SqlValue[]) => (check(), inner.run(sql, params)),
    exec: async (sql: string) => (check(), inner.exec(sql)),
  };
}
