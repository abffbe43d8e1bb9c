/**
 * Many rows into one table, the fastest way each database offers through the common interface.
 *
 * PostgreSQL: one `INSERT … SELECT * FROM unnest($1::type[], $2::type[], …)` per 50 000 rows — a column's
 * values travel as one array parameter, so the statement is short and parsed once, instead of a VALUES list
 * of 15 000 placeholders per 1 000 rows, and the array literals are written here (pg's own serialiser cost 2.9
 * s per 200 000 rows). Catalog node rows (15 columns), 200 000 per transaction, one local server, on the
 * 2-core VM at load 9–13 (`node --import tsx tests/bench/sql-insert.bench.ts`): VALUES ×1000 13.7–19.4 k
 * rows/s, insertMany 21–23 k rows/s, publishDataset end to end 27–33 k rows/s (the rest is the server's
 * index and foreign-key work per row).
 * sqlite: multi-row VALUES statements (kept prepared by the driver: the same text for every full batch),
 * under its 32 766-parameter limit.
 */
import { bindValue } from './dialect.ts';
import type { Sql, SqlValue } from './types.ts';

const PG_ROWS = 50_000;
const SQLITE_PARAMS = 32_000;
const NAME = /^[A-Za-z_][A-Za-z0-9_]*$/;

/** `INSERT INTO table (cols) VALUES (?, …), (?, …)` for `rows` rows. */
export function insertValuesSql(table: string, columns: readonly string[], rows: number): string {
  const one = `(${columns.map(() => '?').join(', ')})`;
  return `INSERT INTO ${table} (${columns.join(', ')}) VALUES ${Array.from({ length: rows }, () => one).join(', ')}`;
}

/** Inserts `rows` (each in `columns` order) into `table`; returns how many. Inside a transaction, pass its `tx`. */
export async function insertMany(sql: Sql, table: string, columns: readonly string[], rows: readonly (readonly SqlValue[])[]): Promise<number> {
  if (!NAME.test(table) || !columns.length || !columns.every((c) => NAME.test(c)))
    throw new Error(`insertMany: table and columns must be plain names (got ${table} (${columns.join(', ')}))`);
  for (const [i, r] of rows.entries())
    if (r.length !== columns.length) throw new Error(`insertMany into ${table}: row ${i} has ${r.length} values for ${columns.length} columns`);
  if (!rows.length) return 0;
  if (sql.dialect === 'postgres') {
    const types = await columnTypes(sql, table, columns);
    const text = `INSERT INTO ${table} (${columns.join(', ')}) SELECT * FROM unnest(${types.map((t) => `CAST(? AS ${t}[])`).join(', ')})`;
    for (let i = 0; i < rows.length; i += PG_ROWS) {
      const part = rows.slice(i, i + PG_ROWS);
      await sql.run(text, columns.map((_c, j) => arrayLiteral(part, j)));
    }
    return rows.length;
  }
  const batch = Math.max(1, Math.floor(SQLITE_PARAMS / columns.length));
  for (let i = 0; i < rows.length; i += batch) {
    const part = rows.slice(i, i + batch);
    await sql.run(insertValuesSql(table, columns, part.length), part.flat());
  }
  return rows.length;
}

/**
 * Column `j` of `rows` as a PostgreSQL array literal (`{1,2.5,NULL,"a\\"b"}`). Written here rather than left to
 * pg, whose generic array serialiser took 2.9 s of the 7.3 s a 200 000-row, 15-column insert took.
 */
export function arrayLiteral(rows: readonly (readonly SqlValue[])[], j: number): string {
  const out: string[] = new Array(rows.length);
  for (let i = 0; i < rows.length; i++) {
    const v = bindValue(rows[i]![j], 'postgres');
    if (v === null) out[i] = 'NULL';
    else if (typeof v === 'number') out[i] = String(v);
    else if (Buffer.isBuffer(v)) out[i] = `"\\\\x${v.toString('hex')}"`;
    else out[i] = `"${String(v).replace(/[\\"]/g, '\\$&')}"`;
  }
  return `{${out.join(',')}}`;
}

/** The declared type of each column (as `format_type` spells it: what the array casts need). */
async function columnTypes(sql: Sql, table: string, columns: readonly string[]): Promise<string[]> {
  const found = await sql.all<{ name: string; type: string }>(
    `SELECT a.attname AS name, format_type(a.atttypid, a.atttypmod) AS type FROM pg_attribute a
      WHERE a.attrelid = to_regclass(?) AND a.attnum > 0 AND NOT a.attisdropped`, [table]);
  const byName = new Map(found.map((r) => [r.name, r.type]));
  return columns.map((c) => {
    const t = byName.get(c);
    if (!t) throw new Error(found.length ? `insertMany: table ${table} has no column ${c}` : `insertMany: no table ${table} in the schema`);
    return t;
  });
}
