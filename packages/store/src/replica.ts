/**
 * Cluster mode's catalog reads: a local sqlite copy (`catalog-replica.sqlite`, the same schema) of the shared
 * PostgreSQL catalog, so the many synchronous metadata readers (tiles, pipeline, export, panorama, measure)
 * stay synchronous and as fast as on the embedded catalog.
 *
 * Dataset versions and layer versions are immutable (a re-ingest or a rewrite is a new version with new
 * rows), so a sync copies the rows of versions the replica lacks and drops the versions the catalog no longer
 * has. Its reads of the catalog happen between two reads of the change counter: when the counter moved
 * meanwhile the reads may mix two states and are done again; when not they saw one committed state, which
 * is then applied in one sqlite transaction. A reader of the replica so sees a publication whole or not at
 * all, never half of one.
 */
import type Database from 'better-sqlite3';
import type { SqlValue } from '@vantage/sql';
import type { DatasetMeta } from './catalog.ts';
import type { LayerMeta } from './layers.ts';
import { DATASET_COLUMNS, LAYER_COLUMNS, LAYER_NODE_COLUMNS, NODE_COLUMNS, insertSql, type RemoteCatalog } from './remote.ts';

const ATTEMPTS = 5;

export interface SyncResult {
  /** Whether the replica changed. */
  changed: boolean;
  /** Dataset versions (`DatasetMeta.dir`) the replica no longer has. */
  droppedDatasets: string[];
  /** Layer publications the replica no longer has. */
  droppedLayers: LayerMeta[];
}

interface LayerRow { dataset_id: string; name: string; version: string; dataset_dir: string; meta: string; run_id: string | null; created_at: string }

const layerId = (datasetId: string, name: string, version: string): string => `${datasetId}\n${name}\n${version}`;

export function replicaVersion(db: Database.Database): number {
  return Number((db.prepare('SELECT version FROM catalog_state WHERE id = 1').get() as { version: number } | undefined)?.version ?? 0);
}

/** Brings the replica to the catalog's current state (one read when nothing changed). */
export async function syncReplica(db: Database.Database, remote: RemoteCatalog): Promise<SyncResult> {
  const none: SyncResult = { changed: false, droppedDatasets: [], droppedLayers: [] };
  let v1 = await remote.version();
  for (let attempt = 0; attempt < ATTEMPTS; attempt++) {
    if (v1 <= replicaVersion(db)) return none;
    const sql = remote.sql;
    const base = replicaVersion(db);
    const datasets = await sql.all<{ id: string; meta: string }>('SELECT id, meta FROM datasets');
    const layers = await sql.all<LayerRow>(`SELECT ${LAYER_COLUMNS.join(', ')} FROM layers`);
    const haveDs = new Map((db.prepare('SELECT id, meta FROM datasets').all() as { id: string; meta: string }[]).map((r) => [r.id, r.meta]));
    const haveLayers = new Set((db.prepare('SELECT dataset_id, name, version FROM layers').all() as LayerRow[]).map((r) => layerId(r.dataset_id, r.name, r.version)));
    const newDs = datasets.filter((d) => haveDs.get(d.id) !== d.meta);
    const replaced = new Set(newDs.map((d) => d.id));
    // A replaced dataset's rows cascade in the replica: its layers are copied again with it.
    const newLayers = layers.filter((l) => replaced.has(l.dataset_id) || !haveLayers.has(layerId(l.dataset_id, l.name, l.version)));
    const nodeRows = new Map<string, Record<string, unknown>[]>();
    for (const d of newDs) nodeRows.set(d.id, await sql.all(`SELECT ${NODE_COLUMNS.join(', ')} FROM nodes WHERE dataset_id = ?`, [d.id]));
    const layerNodeRows = new Map<LayerRow, Record<string, unknown>[]>();
    for (const l of newLayers) {
      layerNodeRows.set(l, await sql.all(`SELECT ${LAYER_NODE_COLUMNS.join(', ')} FROM layer_nodes WHERE dataset_id = ? AND layer = ?`, [l.dataset_id, l.name]));
    }
    const v2 = await remote.version();
    if (v2 !== v1) { v1 = v2; continue; }
    const r = apply(db, base, v1, datasets, layers, newDs, newLayers, nodeRows, layerNodeRows);
    if (r) return r;
  }
  throw new Error(`catalog replica: the catalog changed during each of ${ATTEMPTS} syncs in a row; try again`);
}

/** Null when another process on this folder synced to another state since `base` (the diff is stale). */
function apply(db: Database.Database, base: number, version: number, datasets: { id: string; meta: string }[], layers: LayerRow[],
  newDs: { id: string; meta: string }[], newLayers: LayerRow[], nodeRows: Map<string, Record<string, unknown>[]>,
  layerNodeRows: Map<LayerRow, Record<string, unknown>[]>): SyncResult | null {
  const insDataset = db.prepare(insertSql('datasets', DATASET_COLUMNS, 1));
  const insNode = db.prepare(insertSql('nodes', NODE_COLUMNS, 1));
  const insLayer = db.prepare(insertSql('layers', LAYER_COLUMNS, 1));
  const insLayerNode = db.prepare(insertSql('layer_nodes', LAYER_NODE_COLUMNS, 1));
  const tx = db.transaction((): SyncResult | null => {
    // Another process on this folder may have synced meanwhile (to this state or a later one).
    const now = replicaVersion(db);
    if (now >= version) return { changed: false, droppedDatasets: [], droppedLayers: [] };
    if (now !== base) return null;
    const keepDs = new Map(datasets.map((d) => [d.id, d.meta]));
    const droppedDatasets: string[] = [];
    for (const r of db.prepare('SELECT id, meta FROM datasets').all() as { id: string; meta: string }[]) {
      const now = keepDs.get(r.id);
      if (now === r.meta) continue;
      // Its rows go (nodes and layers cascade); its folder too unless the new rows name the same one.
      const dir = (JSON.parse(r.meta) as DatasetMeta).dir;
      if (now === undefined || (JSON.parse(now) as DatasetMeta).dir !== dir) droppedDatasets.push(dir);
      db.prepare('DELETE FROM datasets WHERE id = ?').run(r.id);
    }
    const keepLayers = new Set(layers.map((l) => layerId(l.dataset_id, l.name, l.version)));
    const droppedLayers: LayerMeta[] = [];
    for (const r of db.prepare(`SELECT ${LAYER_COLUMNS.join(', ')} FROM layers`).all() as LayerRow[]) {
      if (keepLayers.has(layerId(r.dataset_id, r.name, r.version))) continue;
      droppedLayers.push(JSON.parse(r.meta) as LayerMeta);
      db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(r.dataset_id, r.name);
    }
    for (const d of newDs) {
      const m = JSON.parse(d.meta) as DatasetMeta;
      insDataset.run([m.id, m.name, d.meta, m.pointCount, m.nodeCount, m.bytes, m.frame, m.quadKey, m.footprint[0], m.footprint[1], m.footprint[2], m.footprint[3], m.createdAt]);
      for (const n of nodeRows.get(d.id)!) insNode.run(NODE_COLUMNS.map((c) => n[c] as SqlValue));
    }
    for (const l of newLayers) {
      insLayer.run(LAYER_COLUMNS.map((c) => l[c]));
      for (const n of layerNodeRows.get(l)!) insLayerNode.run(LAYER_NODE_COLUMNS.map((c) => n[c] as SqlValue));
    }
    db.prepare('UPDATE catalog_state SET version = ? WHERE id = 1').run(version);
    return { changed: true, droppedDatasets, droppedLayers };
  });
  return tx.immediate();
}
