/**
 * Step 1 of the access migrations is one portable text now (dialect.ts translates it): the schema it makes
 * must be the one the two texts that shipped made — sqlite byte for byte (the same text), PostgreSQL column
 * for column, constraint for constraint, index for index (what `\d` shows, from the catalogs).
 */
import crypto from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, expect, it } from 'vitest';
import { startPostgres, type RunningPostgres } from '@vantage/cluster';
import { migrate, migrationSql, openSql, type Migration, type SqlDb } from '@vantage/sql';
import { MIGRATIONS } from '../src/db.ts';

// Step 1 exactly as it shipped before it was one portable text (commit 492af1f: a sqlite and a PostgreSQL
// text). Existing databases ran these; the portable text must give the same schema.
const shipped = (dialect: 'postgres') => fs.readFileSync(new URL(`./step1-shipped.${dialect}.sql`, import.meta.url), 'utf8');
// sqlite's text is kept as its SHA-256 only: the portable text must give exactly it, and then a new file is
// made exactly as before (its sqlite_master is that text).
const SHIPPED_SQLITE_1_SHA256 = '81739f9ee5411f9d6fd2ee167cee8e491ad79ccc4fc962fb230d44b2ecf1fc3b';
const SHIPPED_POSTGRES_1 = shipped('postgres');
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-access-schema-'));
let pg: RunningPostgres;
const SHIPPED: Migration[] = [{ sqlite: migrationSql(MIGRATIONS[0], 'sqlite'), postgres: SHIPPED_POSTGRES_1 }, ...MIGRATIONS.slice(1)];

beforeAll(async () => {
  pg = await startPostgres({ dir: path.join(tmp, 'pg') });
});
afterAll(async () => {
  await pg?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

async function schemaOf(target: string, steps: Migration[], describe: (db: SqlDb) => Promise<unknown>): Promise<unknown> {
  const db = await openSql(target, { schema: 'access' });
  try {
    await migrate(db, 'access', steps);
    return await describe(db);
  } finally {
    await db.close();
  }
}

it('sqlite gets the text that shipped, so new files are made as before', () => {
  const text = migrationSql(MIGRATIONS[0], 'sqlite');
  expect(text).toMatch(/seq INTEGER PRIMARY KEY AUTOINCREMENT,/);
  expect(crypto.createHash('sha256').update(text).digest('hex')).toBe(SHIPPED_SQLITE_1_SHA256);
});

it('PostgreSQL gets the schema the shipped text made', async () => {
  const describe = async (db: SqlDb) => ({
    columns: await db.all(`SELECT table_name, column_name, ordinal_position, data_type, udt_name, is_nullable, column_default, is_identity, identity_generation
      FROM information_schema.columns WHERE table_schema = 'access' ORDER BY table_name, ordinal_position`),
    constraints: await db.all(`SELECT cl.relname AS tbl, co.conname, pg_get_constraintdef(co.oid) AS def
      FROM pg_constraint co JOIN pg_class cl ON cl.oid = co.conrelid JOIN pg_namespace n ON n.oid = cl.relnamespace
      WHERE n.nspname = 'access' ORDER BY cl.relname, co.conname`),
    indexes: await db.all(`SELECT tablename, indexname, indexdef FROM pg_indexes WHERE schemaname = 'access' ORDER BY tablename, indexname`),
    extensions: await db.all(`SELECT e.extname, n.nspname FROM pg_extension e JOIN pg_namespace n ON n.oid = e.extnamespace ORDER BY e.extname`),
  });
  const before = (await schemaOf(await pg.database('shipped'), SHIPPED, describe)) as { columns: { udt_name: string }[] };
  const now = await schemaOf(await pg.database('now'), MIGRATIONS, describe);
  expect(before.columns.map((c) => c.udt_name)).toEqual(expect.arrayContaining(['citext', 'int4', 'int8']));
  expect(now).toEqual(before);
});
