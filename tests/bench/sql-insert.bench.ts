/**
 * Catalog publication speed on PostgreSQL: node rows per second into `catalog.nodes` on a local server
 * (started here in a temp folder, through @vantage/cluster), by the catalog's previous insert (multi-row
 * VALUES, 1 000 rows = 15 000 parameters per statement) and by @vantage/sql `insertMany` (unnest of one
 * array per column), then `RemoteCatalog.publishDataset` end to end. Also sqlite's insertMany for scale.
 * Figures (2-core VM, load 9–13): see packages/sql/src/bulk.ts.
 *   node --import tsx tests/bench/sql-insert.bench.ts [nodes=200000]
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startPostgres } from '@vantage/cluster';
import { insertMany, insertValuesSql, migrate, openSql, type Sql, type SqlValue } from '@vantage/sql';
import type { DatasetMeta, NodeRecord } from '../../packages/store/src/catalog.ts';
import { DATASET_COLUMNS, NODE_COLUMNS, RemoteCatalog, datasetValues, nodeValues } from '../../packages/store/src/remote.ts';
import { CATALOG_MIGRATIONS } from '../../packages/store/src/schema.ts';

const N = Number(process.argv[2] ?? 200_000);
const nodes: NodeRecord[] = Array.from({ length: N }, (_v, i) => ({
  key: `${i % 20}-${i}-${i * 3}-${i * 7}`, level: i % 20, numPoints: 1000 + i, byteOffset: i * 16_384, byteSize: 16_000 + (i % 100),
  min: [i * 0.5, i * 0.25, -10.125], max: [i * 0.5 + 1, i * 0.25 + 1, 90.5], spacing: 0.5 / (1 + (i % 20)), geometricError: 1 / (1 + i), childMask: i % 256,
}) as unknown as NodeRecord);
const meta = (id: string) => ({ id, name: id, pointCount: N * 1000, nodeCount: N, bytes: N * 16_000, frame: 'local', quadKey: '',
  footprint: [0, 0, 1, 1], createdAt: new Date(0).toISOString(), dir: `${id}@1` }) as unknown as DatasetMeta;

async function previous(tx: Sql, table: string, columns: readonly string[], rows: SqlValue[][]): Promise<void> {
  for (let i = 0; i < rows.length; i += 1000) {
    const part = rows.slice(i, i + 1000);
    await tx.run(insertValuesSql(table, columns, part.length), part.flat());
  }
}

async function timed(label: string, fn: () => Promise<void>): Promise<void> {
  const t0 = performance.now();
  await fn();
  const s = (performance.now() - t0) / 1000;
  console.log(`${label.padEnd(44)} ${N} rows  ${s.toFixed(2)} s  ${Math.round(N / s).toLocaleString('en')} rows/s`);
}

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-sql-bench-'));
const pg = await startPostgres({ dir: path.join(tmp, 'pg') });
try {
  const db = await openSql(pg.url, { schema: 'catalog' });
  await migrate(db, 'catalog', CATALOG_MIGRATIONS);
  const rowsOf = (id: string) => nodes.map((n) => nodeValues(id, n));
  for (const round of [1, 2]) {
    for (const [label, fn] of [['postgres VALUES ×1000 (before)', previous], ['postgres insertMany (unnest)', insertMany]] as const) {
      const id = `d${round}${label.length}`;
      const rows = rowsOf(id);
      await db.run(insertValuesSql('datasets', DATASET_COLUMNS, 1), datasetValues(meta(id)));
      await timed(`${label} r${round}`, () => db.transaction(async (tx) => { await fn(tx, 'nodes', NODE_COLUMNS, rows); }));
      await db.run('DELETE FROM datasets WHERE id = ?', [id]);
    }
  }
  const remote = new RemoteCatalog(db);
  await timed('postgres RemoteCatalog.publishDataset', async () => { await remote.publishDataset(meta('pub'), nodes); });
  const check = await db.get<{ n: number; s: number }>('SELECT count(*) AS n, sum(byte_offset) AS s FROM nodes WHERE dataset_id = ?', ['pub']);
  if (check?.n !== N) throw new Error(`expected ${N} rows, found ${check?.n}`);
  await db.close();
  const lite = await openSql(path.join(tmp, 'catalog.sqlite'));
  await migrate(lite, 'catalog', CATALOG_MIGRATIONS);
  await lite.run(insertValuesSql('datasets', DATASET_COLUMNS, 1), datasetValues(meta('s')));
  await timed('sqlite insertMany', () => lite.transaction(async (tx) => { await insertMany(tx, 'nodes', NODE_COLUMNS, rowsOf('s')); }));
  await lite.close();
} finally {
  await pg.stop();
  fs.rmSync(tmp, { recursive: true, force: true });
}
