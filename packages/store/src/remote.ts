/**
 * The catalog's writes on a shared database (`@vantage/sql`, PostgreSQL in cluster mode): the same tables and
 * rows as the embedded catalog's writes in catalog.ts, in portable SQL. Every write that changes what readers
 * see first bumps `catalog_state.version` in its transaction: that row lock orders the catalog's writers
 * (what sqlite's BEGIN IMMEDIATE does for the embedded catalog), and replicas see the change with one read.
 */
import os from 'node:os';
import { insertMany, insertValuesSql, type Sql, type SqlDb, type SqlValue } from '@vantage/sql';
import type { DatasetMeta, NodeRecord } from './catalog.ts';
import { StoreKeys } from './files.ts';
import { RECORD_GARBAGE } from './gc.ts';
import type { LayerMeta, LayerNodeRecord } from './layers.ts';

export const NODE_COLUMNS = ['dataset_id', 'key', 'level', 'num_points', 'byte_offset', 'byte_size', 'minx', 'miny', 'minz', 'maxx', 'maxy', 'maxz', 'spacing', 'geometric_error', 'child_mask'] as const;
export const LAYER_COLUMNS = ['dataset_id', 'name', 'version', 'dataset_dir', 'meta', 'run_id', 'created_at'] as const;
export const LAYER_NODE_COLUMNS = ['dataset_id', 'layer', 'key', 'num_points', 'byte_offset', 'byte_size'] as const;
export const DATASET_COLUMNS = ['id', 'name', 'meta', 'point_count', 'node_count', 'bytes', 'frame', 'quad_key', 'fp_minx', 'fp_miny', 'fp_maxx', 'fp_maxy', 'created_at'] as const;

export const nodeValues = (datasetId: string, n: NodeRecord): SqlValue[] => [datasetId, n.key, n.level, n.numPoints, n.byteOffset, n.byteSize,
  n.min[0], n.min[1], n.min[2], n.max[0], n.max[1], n.max[2], n.spacing, n.geometricError, n.childMask];

export const datasetValues = (meta: DatasetMeta): SqlValue[] => [meta.id, meta.name, JSON.stringify(meta), meta.pointCount, meta.nodeCount, meta.bytes,
  meta.frame, meta.quadKey, meta.footprint[0], meta.footprint[1], meta.footprint[2], meta.footprint[3], meta.createdAt];

/** One row's INSERT (the replica's prepared statements); many rows go through insertMany. */
export const insertSql = insertValuesSql;

async function bump(tx: Sql): Promise<void> {
  await tx.run('UPDATE catalog_state SET version = version + 1 WHERE id = 1');
}

export class RemoteCatalog {
  constructor(readonly sql: SqlDb) {}

  async version(): Promise<number> {
    const r = await this.sql.get<{ version: number | string }>('SELECT version FROM catalog_state WHERE id = 1');
    return Number(r?.version ?? 0);
  }

  /**
   * The dataset's current row, replaced by `meta` and its nodes in one transaction; returns the replaced version.
   * `due` (ms since the epoch; 0: none): the replaced version's objects are recorded as garbage due then (gc.ts).
   */
  async publishDataset(meta: DatasetMeta, nodes: NodeRecord[], due = 0): Promise<DatasetMeta | undefined> {
    return this.sql.transaction(async (tx) => {
      await bump(tx);
      const previous = await currentDataset(tx, meta.id);
      if (due && previous && previous.dir !== meta.dir) await tx.run(RECORD_GARBAGE, [StoreKeys.dataset(previous.dir), due]);
      await tx.run('DELETE FROM datasets WHERE id = ?', [meta.id]);
      await tx.run(insertSql('datasets', DATASET_COLUMNS, 1), datasetValues(meta));
      // One unnest statement per 50 000 rows on PostgreSQL (bulk.ts: ~2× the multi-row VALUES it replaced).
      await insertMany(tx, 'nodes', NODE_COLUMNS, nodes.map((n) => nodeValues(meta.id, n)));
      return previous;
    });
  }

  /** Removes the dataset's rows (its nodes and layers cascade); returns the removed version. */
  async deleteDataset(id: string, due = 0): Promise<DatasetMeta | undefined> {
    return this.sql.transaction(async (tx) => {
      await bump(tx);
      const previous = await currentDataset(tx, id);
      await tx.run('DELETE FROM datasets WHERE id = ?', [id]);
      if (due && previous) await tx.run(RECORD_GARBAGE, [StoreKeys.dataset(previous.dir), due]);
      return previous;
    });
  }

  /**
   * Replaces a layer of the same name; `check(current)` runs under the write lock (after the bump) and throws
   * when the dataset is gone or was re-ingested. Returns the replaced layer.
   */
  async publishLayer(meta: LayerMeta, nodes: LayerNodeRecord[], check: (current: DatasetMeta | undefined) => void, due = 0): Promise<LayerMeta | undefined> {
    return this.sql.transaction(async (tx) => {
      await bump(tx);
      const ds = await currentDataset(tx, meta.datasetId);
      check(ds);
      const previous = await currentLayer(tx, ds!, meta.name);
      if (due && previous && previous.version !== meta.version) await tx.run(RECORD_GARBAGE, [layerPrefix(previous), due]);
      await tx.run('DELETE FROM layers WHERE dataset_id = ? AND name = ?', [meta.datasetId, meta.name]);
      await tx.run(insertSql('layers', LAYER_COLUMNS, 1), [meta.datasetId, meta.name, meta.version, meta.datasetDir, JSON.stringify(meta), meta.runId, meta.createdAt]);
      await insertMany(tx, 'layer_nodes', LAYER_NODE_COLUMNS, nodes.map((n) => [meta.datasetId, meta.name, n.key, n.numPoints, n.byteOffset, n.byteSize]));
      return previous;
    });
  }

  /** Removes a layer of the dataset's current version; returns it, or undefined when there was none. */
  async deleteLayer(datasetId: string, name: string, due = 0): Promise<LayerMeta | undefined> {
    return this.sql.transaction(async (tx) => {
      await bump(tx);
      const ds = await currentDataset(tx, datasetId);
      const layer = ds && await currentLayer(tx, ds, name);
      if (layer) await tx.run('DELETE FROM layers WHERE dataset_id = ? AND name = ?', [datasetId, name]);
      if (due && layer) await tx.run(RECORD_GARBAGE, [layerPrefix(layer), due]);
      return layer;
    });
  }

  async beginJob(id: string, datasetId: string, inputs: string[]): Promise<void> {
    await this.sql.run("INSERT INTO ingest_jobs (id, dataset_id, inputs, state, started_at, host) VALUES (?, ?, ?, 'running', ?, ?)",
      [id, datasetId, JSON.stringify(inputs), new Date().toISOString(), os.hostname()]);
  }

  /** Running jobs of this host whose process is gone are failed (the embedded catalog's `cleanup` rule, per host). */
  async failDeadJobs(alive: (pid: number) => boolean): Promise<number> {
    const rows = await this.sql.all<{ id: string }>("SELECT id FROM ingest_jobs WHERE state = 'running' AND host = ?", [os.hostname()]);
    let n = 0;
    for (const j of rows) {
      const pid = Number(/^(\d+)-/.exec(j.id)?.[1]);
      if (pid && alive(pid)) continue;
      n += (await this.sql.run("UPDATE ingest_jobs SET state = 'failed', error = 'process ended before the ingest finished', finished_at = ? WHERE id = ? AND state = 'running'",
        [new Date().toISOString(), j.id])).changes;
    }
    return n;
  }

  async finishJob(id: string, error?: string): Promise<void> {
    await this.sql.run('UPDATE ingest_jobs SET state = ?, error = ?, finished_at = ? WHERE id = ?',
      [error ? 'failed' : 'done', error ?? null, new Date().toISOString(), id]);
  }
}

/** The object prefix of one layer publication. */
export const layerPrefix = (l: LayerMeta): string => StoreKeys.layer(l.datasetDir, l.name, l.version);

async function currentDataset(tx: Sql, id: string): Promise<DatasetMeta | undefined> {
  const r = await tx.get<{ meta: string }>('SELECT meta FROM datasets WHERE id = ?', [id]);
  return r ? JSON.parse(r.meta) as DatasetMeta : undefined;
}

async function currentLayer(tx: Sql, ds: DatasetMeta, name: string): Promise<LayerMeta | undefined> {
  const r = await tx.get<{ meta: string }>('SELECT meta FROM layers WHERE dataset_id = ? AND name = ? AND dataset_dir = ?', [ds.id, name, ds.dir]);
  return r ? JSON.parse(r.meta) as LayerMeta : undefined;
}
