/**
 * One contract, both drivers: sqlite in a temp file and a real PostgreSQL started for this file
 * (@vantage/cluster startPostgres). Each PostgreSQL case gets its own schema, as components do.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, type RunningPostgres } from '@vantage/cluster';
import Database from 'better-sqlite3';
import { insertMany, migrate, migrateSync, migrationSql, openSql, openSqliteSync, schemaVersion, sqlErrorKind, toPostgresPlaceholders, type SqlDb } from '@vantage/sql';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-sql-'));
let pg: RunningPostgres;
let seq = 0;

beforeAll(async () => {
  pg = await startPostgres({ dir: path.join(tmp, 'pg') });
});
afterAll(async () => {
  await pg?.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
});

type Open = (name?: string) => Promise<SqlDb>;
const drivers: [string, Open][] = [
  ['sqlite', async (name) => openSql(path.join(tmp, `${name ?? `db${++seq}`}.sqlite`))],
  ['postgres', async (name) => openSql(pg.url, { schema: name ?? `s${++seq}` })],
];

const TABLE = `CREATE TABLE items (
  id INTEGER PRIMARY KEY,
  name TEXT NOT NULL UNIQUE,
  size INTEGER NOT NULL DEFAULT 0,
  flag INTEGER NOT NULL DEFAULT 0,
  data BLOB
)`;

describe('dialect', () => {
  it('translates migration text: NOCASE columns, INT32, one-dialect fragments', () => {
    const step = `CREATE TABLE t (id /*sqlite:INTEGER PRIMARY KEY AUTOINCREMENT*//*postgres:BIGINT PRIMARY KEY*/, name TEXT NOT NULL UNIQUE COLLATE NOCASE, f INT32 NOT NULL, at INTEGER, note TEXT DEFAULT 'INT32 /*sqlite:x*/')`;
    expect(migrationSql(step, 'sqlite')).toBe(`CREATE TABLE t (id INTEGER PRIMARY KEY AUTOINCREMENT, name TEXT NOT NULL UNIQUE COLLATE NOCASE, f INTEGER NOT NULL, at INTEGER, note TEXT DEFAULT 'INT32 /*sqlite:x*/')`);
    expect(migrationSql(step, 'postgres')).toBe(`CREATE EXTENSION IF NOT EXISTS citext;\nCREATE TABLE t (id BIGINT PRIMARY KEY, name CITEXT NOT NULL UNIQUE, f INTEGER NOT NULL, at BIGINT, note TEXT DEFAULT 'INT32 /*sqlite:x*/')`);
    expect(() => migrationSql('SELECT name FROM t ORDER BY name COLLATE NOCASE', 'postgres')).toThrow(/COLLATE NOCASE/);
  });

  it('turns ? into $n outside literals, identifiers and comments', () => {
    expect(toPostgresPlaceholders(`SELECT ? , 'a?''b?' , "c?" -- d?\n, ? /* ? */ , $x$ ? $x$, ?`)).toEqual({
      text: `SELECT $1 , 'a?''b?' , "c?" -- d?\n, $2 /* ? */ , $x$ ? $x$, $3`,
      count: 3,
    });
  });
});

describe.each(drivers)('%s', (dialect, open) => {
  const withDb = async (fn: (db: SqlDb) => Promise<void>, name?: string) => {
    const db = await open(name);
    try {
      await fn(db);
    } finally {
      await db.close();
    }
  };
  const setup = async (db: SqlDb) => migrate(db, 'test', [TABLE]);

  it('CRUD with changes counted alike', () =>
    withDb(async (db) => {
      expect(db.dialect).toBe(dialect);
      await setup(db);
      expect(await db.run('INSERT INTO items (name, size) VALUES (?, ?)', ['a', 1])).toEqual({ changes: 1 });
      const back = await db.get<{ id: number }>('INSERT INTO items (name, size) VALUES (?, ?) RETURNING id', ['b', 2]);
      expect(typeof back?.id).toBe('number');
      expect(await db.run('INSERT INTO items (name) VALUES (?) ON CONFLICT (name) DO NOTHING', ['a'])).toEqual({ changes: 0 });
      expect(await db.run('INSERT INTO items (name, size) VALUES (?, ?) ON CONFLICT (name) DO UPDATE SET size = excluded.size', ['a', 5])).toEqual({ changes: 1 });
      expect(await db.run('UPDATE items SET size = size WHERE size > ?', [0])).toEqual({ changes: 2 });
      expect(await db.all('SELECT name, size FROM items ORDER BY name')).toEqual([{ name: 'a', size: 5 }, { name: 'b', size: 2 }]);
      expect(await db.get('SELECT name FROM items WHERE name = ?', ['zz'])).toBeUndefined();
      expect(await db.get('SELECT count(*) AS n, sum(size) AS s FROM items')).toEqual({ n: 2, s: 7 });
      expect(await db.run('DELETE FROM items WHERE name = ?', ['b'])).toEqual({ changes: 1 });
      const dup = await db.run('INSERT INTO items (name) VALUES (?)', ['a']).catch((e) => e);
      expect(sqlErrorKind(dup)).toBe('unique');
      expect(String(dup.message)).toContain('INSERT INTO items (name) VALUES');
    }));

  it('insertMany keeps every value as it was (quotes, braces, NULL, floats, big integers, bytes)', () =>
    withDb(async (db) => {
      await migrate(db, 'bulk', ['CREATE TABLE b (id INTEGER NOT NULL, name TEXT, v REAL, f INT32 NOT NULL, data BLOB)']);
      const names = ['plain', 'a "quoted", {braced} \\ back\\slash', 'NULL', '', 'ünï ✓', null];
      const rows = Array.from({ length: 1203 }, (_v, i) => [2 ** 50 + i, names[i % names.length], i % 7 ? i / 3 : null, i % 2 === 0, i % 5 ? Buffer.from([i & 255, 0, 92, 34]) : null]);
      expect(await insertMany(db, 'b', ['id', 'name', 'v', 'f', 'data'], rows)).toBe(rows.length);
      const back = await db.all<{ id: number; name: string | null; v: number | null; f: number; data: Buffer | null }>('SELECT id, name, v, f, data FROM b ORDER BY id');
      expect(back.map((r) => [r.id, r.name, r.v, r.f, r.data])).toEqual(rows.map((r) => [r[0], r[1], r[2], r[3] ? 1 : 0, r[4]]));
      await expect(insertMany(db, 'b', ['id', 'nope'], [[1, 2]])).rejects.toThrow(/nope/);
      await expect(insertMany(db, 'b', ['id'], [[1, 2]])).rejects.toThrow(/row 0 has 2 values for 1 columns/);
    }));

  it("keeps '?' inside string literals", () =>
    withDb(async (db) => {
      await setup(db);
      await db.run("INSERT INTO items (name, size) VALUES ('what?', ?)", [3]);
      expect(await db.get("SELECT name, size FROM items WHERE name = 'what?' AND size = ?", [3])).toEqual({ name: 'what?', size: 3 });
      expect(await db.get("SELECT 'it''s ?' AS t, ? AS u", ['x'])).toEqual({ t: "it's ?", u: 'x' });
    }));

  it('integers past 2^31 come back as numbers; past 2^53 is an error on postgres', () =>
    withDb(async (db) => {
      await setup(db);
      const big = 2 ** 52 + 7; // a ms time or byte offset far past int4
      await db.run('INSERT INTO items (name, size) VALUES (?, ?)', ['big', big]);
      await db.run('INSERT INTO items (name, size) VALUES (?, ?)', ['bigint', 5_000_000_000n]);
      expect(await db.all('SELECT size FROM items ORDER BY size')).toEqual([{ size: 5_000_000_000 }, { size: big }]);
      if (dialect === 'postgres') {
        await db.run('INSERT INTO items (name, size) VALUES (?, ?)', ['huge', 2n ** 60n]);
        await expect(db.get('SELECT size FROM items WHERE name = ?', ['huge'])).rejects.toThrow(/past 2\^53/);
      }
    }));

  it('blobs round-trip as Buffers, booleans as 0/1', () =>
    withDb(async (db) => {
      await setup(db);
      const bytes = new Uint8Array(300).map((_, i) => (i * 7) & 255);
      await db.run('INSERT INTO items (name, flag, data) VALUES (?, ?, ?)', ['blob', true, bytes]);
      await db.run('INSERT INTO items (name, flag, data) VALUES (?, ?, ?)', ['buf', false, Buffer.from([0, 255, 0])]);
      const rows = await db.all<{ name: string; flag: number; data: Buffer }>('SELECT name, flag, data FROM items ORDER BY name');
      expect(Buffer.isBuffer(rows[0].data)).toBe(true);
      expect(Buffer.from(rows[0].data).equals(Buffer.from(bytes))).toBe(true);
      expect(rows[1].data).toEqual(Buffer.from([0, 255, 0]));
      expect(rows.map((r) => r.flag)).toEqual([1, 0]);
      expect(await db.get('SELECT count(*) AS n FROM items WHERE flag = ?', [true])).toEqual({ n: 1 });
    }));

  it('commits a transaction, rolls it back on throw', () =>
    withDb(async (db) => {
      await setup(db);
      const r = await db.transaction(async (tx) => {
        await tx.run('INSERT INTO items (name) VALUES (?)', ['kept']);
        return (await tx.get<{ n: number }>('SELECT count(*) AS n FROM items'))!.n;
      });
      expect(r).toBe(1);
      await expect(
        db.transaction(async (tx) => {
          await tx.run('INSERT INTO items (name) VALUES (?)', ['lost']);
          throw new Error('boom');
        }),
      ).rejects.toThrow('boom');
      expect(await db.all('SELECT name FROM items')).toEqual([{ name: 'kept' }]);
      let leaked: import('@vantage/sql').Sql | null = null;
      await db.transaction(async (tx) => void (leaked = tx));
      await expect(leaked!.get('SELECT 1 AS x')).rejects.toThrow(/has ended/);
    }));

  it('read-modify-write transactions running at once lose no update (sqlite: serialised; postgres: retried)', () =>
    withDb(async (db) => {
      await setup(db);
      await db.run('INSERT INTO items (name, size) VALUES (?, ?)', ['counter', 0]);
      let attempts = 0;
      const bump = () =>
        db.transaction(async (tx) => {
          attempts++;
          const { size } = (await tx.get<{ size: number }>('SELECT size FROM items WHERE name = ?', ['counter']))!;
          await new Promise((r) => setTimeout(r, 5)); // others run meanwhile
          await tx.run('UPDATE items SET size = ? WHERE name = ?', [size + 1, 'counter']);
        });
      // Plain calls meanwhile must not land inside a sqlite transaction (they would be rolled back with it).
      const plain = Array.from({ length: 5 }, (_, i) => db.run('INSERT INTO items (name) VALUES (?)', [`plain${i}`]));
      await Promise.all([...Array.from({ length: 8 }, bump), ...plain]);
      expect(await db.get('SELECT size FROM items WHERE name = ?', ['counter'])).toEqual({ size: 8 });
      expect(await db.get("SELECT count(*) AS n FROM items WHERE name LIKE 'plain%'")).toEqual({ n: 5 });
      if (dialect === 'postgres') expect(attempts).toBeGreaterThan(8); // some conflicted and ran again
      else expect(attempts).toBe(8);
    }));

  if (dialect === 'sqlite')
    it('a call on the db itself inside its transaction is an error, not a hang', () =>
      withDb(async (db) => {
        await setup(db);
        await expect(db.transaction(async () => db.get('SELECT 1 AS x'))).rejects.toThrow(/use the Sql the transaction callback gets/);
        expect(await db.get('SELECT 1 AS x')).toEqual({ x: 1 });
      }));

  it('migrates once when run twice and from two connections at once; refuses a newer schema', async () => {
    const name = `mig${++seq}`;
    const steps = [TABLE, 'ALTER TABLE items ADD COLUMN note TEXT', "INSERT INTO items (name, note) VALUES ('seed', 'from step 3')"];
    const a = await open(name);
    const b = await open(name);
    try {
      await Promise.all([migrate(a, 'test', steps), migrate(b, 'test', steps)]);
      await migrate(a, 'test', steps);
      expect(await schemaVersion(a, 'test')).toBe(3);
      expect(await a.all('SELECT name, note FROM items')).toEqual([{ name: 'seed', note: 'from step 3' }]);
      await expect(migrate(b, 'test', steps.slice(0, 2))).rejects.toThrow(/schema version 3, newer than this Vantage knows \(2\)/);
    } finally {
      await a.close();
      await b.close();
    }
  });

  it('translates types for postgres and refuses what has no translation', () =>
    withDb(async (db) => {
      await migrate(db, 'types', ['CREATE TABLE t (id INTEGER PRIMARY KEY AUTOINCREMENT, at INTEGER NOT NULL, v REAL, b BLOB)']);
      await db.run('INSERT INTO t (at, v, b) VALUES (?, ?, ?)', [Date.now(), 0.5, Buffer.from('x')]);
      const row = await db.get<{ id: number; v: number }>('SELECT id, v FROM t');
      expect(row).toEqual({ id: 1, v: 0.5 });
      if (dialect === 'postgres')
        await expect(migrate(db, 'other', ['CREATE TABLE u (name TEXT); CREATE INDEX u_name ON u (name COLLATE NOCASE)'])).rejects.toThrow(/COLLATE NOCASE.*\{ sqlite, postgres \}/);
    }));

  it('a TEXT … COLLATE NOCASE column is unique and matched regardless of case in both', () =>
    withDb(async (db) => {
      await migrate(db, 'nocase', ['CREATE TABLE u (name TEXT NOT NULL UNIQUE COLLATE NOCASE, n INT32 NOT NULL DEFAULT 0)']);
      await db.run('INSERT INTO u (name) VALUES (?)', ['Alice']);
      expect(await db.get('SELECT name FROM u WHERE name = ?', ['aLICE'])).toEqual({ name: 'Alice' });
      expect(sqlErrorKind(await db.run('INSERT INTO u (name) VALUES (?)', ['ALICE']).catch((e) => e))).toBe('unique');
      if (dialect === 'postgres')
        expect(await db.all("SELECT column_name, udt_name FROM information_schema.columns WHERE table_name = 'u' AND table_schema = current_schema() ORDER BY ordinal_position"))
          .toEqual([{ column_name: 'name', udt_name: 'citext' }, { column_name: 'n', udt_name: 'int4' }]);
    }));

  it('errors name the statement and the database, never the password', async () => {
    await withDb(async (db) => {
      const e = await db.get('SELECT nope FROM missing_table WHERE x = ?', [1]).catch((x) => x as Error);
      expect(e).toBeInstanceOf(Error);
      expect(e.message).toContain('SELECT nope FROM missing_table');
      expect(e.message).toContain(dialect === 'sqlite' ? '.sqlite' : '127.0.0.1');
      if (dialect === 'postgres') {
        const password = decodeURIComponent(new URL(pg.url).password);
        expect(e.message).not.toContain(password);
        expect(db.target).not.toContain(password);
      }
    });
    if (dialect === 'postgres') {
      const u = new URL(pg.url);
      u.password = 'not-the-password-xyz';
      const e = await openSql(u.toString(), { schema: 'x' }).catch((x) => x as Error);
      expect(e).toBeInstanceOf(Error);
      expect(e.message).toMatch(/password authentication failed/);
      expect(e.message).not.toContain('not-the-password-xyz');
      const dead = new URL(pg.url);
      dead.port = '1';
      const e2 = await openSql(dead.toString()).catch((x) => x as Error);
      expect(e2.message).toMatch(/127\.0\.0\.1:1/);
      expect(e2.message).not.toContain(decodeURIComponent(new URL(pg.url).password));
    }
  });
});

describe('sqlite files of earlier versions', () => {
  it('carry on from their user_version, asynchronously and synchronously', async () => {
    // As access.sqlite has been kept: better-sqlite3 directly, user_version = steps applied.
    const file = path.join(tmp, 'earlier.sqlite');
    const old = new Database(file);
    old.exec("CREATE TABLE a (id INTEGER PRIMARY KEY, v TEXT); INSERT INTO a (v) VALUES ('kept'); PRAGMA user_version = 1");
    old.close();
    const steps = ['CREATE TABLE a (id INTEGER PRIMARY KEY, v TEXT)', 'ALTER TABLE a ADD COLUMN w TEXT', "UPDATE a SET w = 'step 3'"];
    const db = await openSql(file);
    await migrate(db, 'earlier', steps.slice(0, 2));
    expect(await schemaVersion(db, 'earlier')).toBe(2);
    await db.close();
    const sync = openSqliteSync(file);
    migrateSync(sync, 'earlier', steps);
    expect(sync.raw.pragma('user_version', { simple: true })).toBe(3);
    expect(await sync.all('SELECT v, w FROM a')).toEqual([{ v: 'kept', w: 'step 3' }]);
    expect(() => migrateSync(sync, 'earlier', steps.slice(0, 1))).toThrow(/schema version 3, newer than this Vantage knows \(1\)/);
    await sync.close();
  });
});
