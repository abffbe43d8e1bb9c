import Database from 'better-sqlite3';
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import type { TypedArray } from '@vantage/las/types';
import { allocLayerColumn } from '@vantage/codec';
import type { PointChunk } from '@vantage/las/types';
import { StoreLayout, decodeStoredLayer, decodeStoredNode, decodeStoredNodeAsync, layerFileIn, layerProductIn, nodesFileIn } from './files.ts';
import { DATASET_DIR_RE, DATASET_ID_RE } from './ids.ts';
import { LAYER_MIGRATION, LAYER_NAME_RE, LayerMetaSchema, layerFolderName, type LayerMeta, type LayerNodeRecord } from './layers.ts';
import { cellRect, intersects, type Frame, type Rect } from './quadtree.ts';

/** Per-node metadata row of a dataset's LOD tree. */
export interface NodeRecord {
  key: string; // 'r' + octant digits (x<<2 | y<<1 | z)
  level: number;
  numPoints: number;
  byteOffset: number;
  byteSize: number;
  /** Tight bounds of the node's own points, real coordinates. */
  min: [number, number, number];
  max: [number, number, number];
  /** Average distance between the node's points (its sampling grid cell). */
  spacing: number;
  /** Largest error made by stopping at this node: spacing for inner nodes, 0 for leaves. */
  geometricError: number;
  /** Bit i set when child octant i exists. */
  childMask: number;
}

export const DimensionSchema = z.object({
  name: z.string(),
  type: z.enum(['u8', 'i8', 'u16', 'i16', 'u32', 'i32', 'u64', 'i64', 'f32', 'f64']),
  description: z.string().optional(),
  scale: z.number().optional(),
  offset: z.number().optional(),
  noData: z.number().optional(),
  extra: z.boolean().optional(),
  min: z.number().optional(),
  max: z.number().optional(),
});

const Vec3 = z.tuple([z.number(), z.number(), z.number()]);

export const DatasetMetaSchema = z.object({
  id: z.string().regex(DATASET_ID_RE),
  name: z.string(),
  sources: z.array(z.string()),
  pointCount: z.number().int().nonnegative(),
  nodeCount: z.number().int().nonnegative(),
  depth: z.number().int().nonnegative(),
  bytes: z.number().int().nonnegative(),
  /** Real-coordinate bounds of all points. */
  min: Vec3,
  max: Vec3,
  /** Integer grid: real = int * scale + offset. */
  scale: Vec3,
  offset: Vec3,
  /** Octree root cube in integer grid units: origin and side as a power of two. */
  cubeMin: z.tuple([z.number().int(), z.number().int(), z.number().int()]),
  cubeBits: z.number().int().min(0).max(40),
  /** Points per axis of each node's sampling grid. */
  gridSize: z.number().int().positive(),
  dimensions: z.array(DimensionSchema),
  crs: z.object({ wkt: z.string().optional(), epsg: z.number().optional(), source: z.string(), warning: z.string().optional() }),
  pointFormat: z.number().int(),
  codec: z.string(),
  /** Footprint in the store's overarching quadtree frame. */
  frame: z.enum(['wgs84', 'local']),
  footprint: z.tuple([z.number(), z.number(), z.number(), z.number()]),
  quadKey: z.string(),
  createdAt: z.string(),
  /** Folder under datasets/ holding this version's files; a new ingest of the same id gets a new folder. */
  dir: z.string().regex(DATASET_DIR_RE),
  /**
   * The top-down thumbnail rendered at ingest (`thumbnail.webp` in the dataset folder, files.ts): part of the
   * published version, so it can never show another version's points. Absent for datasets ingested before.
   */
  thumbnail: z.object({ width: z.number().int().positive(), height: z.number().int().positive(), bytes: z.number().int().positive() }).optional(),
});
export type DatasetMeta = z.infer<typeof DatasetMetaSchema>;

const MIGRATIONS: string[] = [
  `CREATE TABLE datasets (
     id TEXT PRIMARY KEY,
     name TEXT NOT NULL,
     meta TEXT NOT NULL,
     point_count INTEGER NOT NULL,
     node_count INTEGER NOT NULL,
     bytes INTEGER NOT NULL,
     frame TEXT NOT NULL,
     quad_key TEXT NOT NULL,
     fp_minx REAL NOT NULL, fp_miny REAL NOT NULL, fp_maxx REAL NOT NULL, fp_maxy REAL NOT NULL,
     created_at TEXT NOT NULL
   );
   CREATE INDEX datasets_quad ON datasets(frame, quad_key);
   CREATE TABLE nodes (
     dataset_id TEXT NOT NULL REFERENCES datasets(id) ON DELETE CASCADE,
     key TEXT NOT NULL,
     level INTEGER NOT NULL,
     num_points INTEGER NOT NULL,
     byte_offset INTEGER NOT NULL,
     byte_size INTEGER NOT NULL,
     minx REAL NOT NULL, miny REAL NOT NULL, minz REAL NOT NULL,
     maxx REAL NOT NULL, maxy REAL NOT NULL, maxz REAL NOT NULL,
     spacing REAL NOT NULL,
     geometric_error REAL NOT NULL,
     child_mask INTEGER NOT NULL,
     PRIMARY KEY (dataset_id, key)
   ) WITHOUT ROWID;
   CREATE TABLE ingest_jobs (
     id TEXT PRIMARY KEY,
     dataset_id TEXT NOT NULL,
     inputs TEXT NOT NULL,
     state TEXT NOT NULL CHECK (state IN ('running','done','failed')),
     started_at TEXT NOT NULL,
     finished_at TEXT,
     error TEXT
   );`,
  // 2: attribute layers (pipeline results stored against a dataset version's nodes).
  LAYER_MIGRATION,
];

/**
 * A store is a folder: `catalog.sqlite` plus `datasets/<id>@<build>/nodes.bin` (the layout: files.ts).
 * A dataset becomes visible only when its folder is in place *and* its catalog rows commit,
 * so a killed ingest leaves at most an orphan folder that `open` cleans up.
 */
export class Store {
  readonly root: string;
  readonly layout: StoreLayout;
  readonly db: Database.Database;
  /** Catalog writes made through this connection (sqlite's data_version only counts other connections'). */
  localWrites = 0;

  private constructor(root: string, db: Database.Database) {
    this.root = root;
    this.layout = new StoreLayout(root);
    this.db = db;
  }

  static open(root: string, opts: { create?: boolean } = {}): Store {
    const create = opts.create ?? true;
    const layout = new StoreLayout(root);
    const dbPath = layout.catalog;
    if (!create && !fs.existsSync(dbPath)) {
      throw new Error(`No Vantage store at ${root} (missing catalog.sqlite); create one with "vantage ingest … --into ${root}"`);
    }
    fs.mkdirSync(layout.datasets, { recursive: true });
    fs.mkdirSync(layout.tmp, { recursive: true });
    const db = new Database(dbPath);
    db.pragma('journal_mode = WAL');
    db.pragma('synchronous = NORMAL');
    db.pragma('foreign_keys = ON');
    db.pragma('busy_timeout = 5000');
    migrate(db);
    const store = new Store(root, db);
    store.cleanup();
    return store;
  }

  close(): void {
    this.db.close();
  }

  /** Folder of the published version of a dataset. */
  datasetDir(id: string): string {
    const meta = this.getDataset(id);
    if (!meta) throw new Error(`No dataset "${id}" in store ${this.root}`);
    return this.layout.dataset(meta.dir);
  }

  /** `nodes.bin` of the published version of a dataset. */
  nodesFile(id: string): string {
    return nodesFileIn(this.datasetDir(id));
  }

  /** A fresh private work folder for an ingest; removed by `cleanup` if the process dies. */
  makeWorkDir(label: string): string {
    const dir = this.layout.ingestWork(label);
    fs.mkdirSync(dir, { recursive: true });
    return dir;
  }

  /** Removes work folders of dead processes and dataset folders no catalog row points at. */
  cleanup(): void {
    const jobs = this.db.prepare("SELECT id FROM ingest_jobs WHERE state = 'running'").all() as { id: string }[];
    const live = new Set<string>();
    for (const j of jobs) {
      const pid = Number(/^(\d+)-/.exec(j.id)?.[1]);
      if (pid && processAlive(pid)) {
        live.add(j.id);
      } else {
        // Jobs whose process is gone are failed, never half-visible.
        this.db.prepare("UPDATE ingest_jobs SET state='failed', error='process ended before the ingest finished', finished_at=? WHERE id=?")
          .run(new Date().toISOString(), j.id);
      }
    }
    const tmp = this.layout.tmp;
    for (const name of fs.readdirSync(tmp)) {
      const pid = Number(/^(\d+)-/.exec(name)?.[1]);
      if (!pid || !processAlive(pid)) fs.rmSync(path.join(tmp, name), { recursive: true, force: true });
    }
    const referenced = new Set(this.listDatasets().map((d) => d.dir));
    for (const name of fs.readdirSync(this.layout.datasets)) {
      const build = name.split('@')[1] ?? '';
      if (!referenced.has(name) && !live.has(build)) fs.rmSync(this.layout.dataset(name), { recursive: true, force: true });
    }
    // Layer folders no catalog row points at: a writer that died between moving its folder into place and
    // committing, or a replaced layer whose folder was not removed yet. A live writer's folder is kept.
    const layerDirs = new Set((this.db.prepare('SELECT dataset_dir, meta FROM layers').all() as { dataset_dir: string; meta: string }[])
      .map((r) => { const m = JSON.parse(r.meta) as LayerMeta; return `${r.dataset_dir}/${layerFolderName(m.name, m.version)}`; }));
    for (const dir of referenced) {
      const ldir = this.layout.layers(dir);
      if (!fs.existsSync(ldir)) continue;
      for (const name of fs.readdirSync(ldir)) {
        const pid = Number(/@(\d+)-/.exec(name)?.[1]);
        if (!layerDirs.has(`${dir}/${name}`) && !(pid && processAlive(pid))) fs.rmSync(path.join(ldir, name), { recursive: true, force: true });
      }
    }
  }

  hasDataset(id: string): boolean {
    return !!this.db.prepare('SELECT 1 FROM datasets WHERE id = ?').get(id);
  }

  listDatasets(): DatasetMeta[] {
    const rows = this.db.prepare('SELECT meta FROM datasets ORDER BY created_at, id').all() as { meta: string }[];
    return rows.map((r) => DatasetMetaSchema.parse(JSON.parse(r.meta)));
  }

  getDataset(id: string): DatasetMeta | undefined {
    const row = this.db.prepare('SELECT meta FROM datasets WHERE id = ?').get(id) as { meta: string } | undefined;
    return row ? DatasetMetaSchema.parse(JSON.parse(row.meta)) : undefined;
  }

  /** Job ids start with the pid, so a dead job is recognised; they double as the build folder suffix. */
  beginJob(datasetId: string, inputs: string[]): string {
    const id = `${process.pid}-${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
    this.db.prepare("INSERT INTO ingest_jobs (id, dataset_id, inputs, state, started_at) VALUES (?, ?, ?, 'running', ?)")
      .run(id, datasetId, JSON.stringify(inputs), new Date().toISOString());
    return id;
  }

  finishJob(jobId: string, error?: string): void {
    this.db.prepare('UPDATE ingest_jobs SET state = ?, error = ?, finished_at = ? WHERE id = ?')
      .run(error ? 'failed' : 'done', error ?? null, new Date().toISOString(), jobId);
  }

  /**
   * Publishes a finished dataset: moves its built folder into place, then commits the catalog rows
   * in one transaction. An existing dataset of the same id is replaced only after the new one is complete.
   */
  publishDataset(builtDir: string, meta: DatasetMeta, nodes: NodeRecord[]): void {
    DatasetMetaSchema.parse(meta);
    const finalDir = this.layout.dataset(meta.dir);
    const previous = this.getDataset(meta.id);
    fs.renameSync(builtDir, finalDir);
    const insertNode = this.db.prepare(
      `INSERT INTO nodes (dataset_id, key, level, num_points, byte_offset, byte_size, minx, miny, minz, maxx, maxy, maxz, spacing, geometric_error, child_mask)
       VALUES (@ds, @key, @level, @numPoints, @byteOffset, @byteSize, @minx, @miny, @minz, @maxx, @maxy, @maxz, @spacing, @geometricError, @childMask)`,
    );
    const tx = this.db.transaction(() => {
      this.db.prepare('DELETE FROM datasets WHERE id = ?').run(meta.id);
      this.db.prepare(
        `INSERT INTO datasets (id, name, meta, point_count, node_count, bytes, frame, quad_key, fp_minx, fp_miny, fp_maxx, fp_maxy, created_at)
         VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)`,
      ).run(meta.id, meta.name, JSON.stringify(meta), meta.pointCount, meta.nodeCount, meta.bytes, meta.frame, meta.quadKey,
        meta.footprint[0], meta.footprint[1], meta.footprint[2], meta.footprint[3], meta.createdAt);
      for (const n of nodes) {
        insertNode.run({
          ds: meta.id, key: n.key, level: n.level, numPoints: n.numPoints, byteOffset: n.byteOffset, byteSize: n.byteSize,
          minx: n.min[0], miny: n.min[1], minz: n.min[2], maxx: n.max[0], maxy: n.max[1], maxz: n.max[2],
          spacing: n.spacing, geometricError: n.geometricError, childMask: n.childMask,
        });
      }
    });
    tx();
    this.localWrites++;
    // Only after the commit: the replaced version's files go.
    if (previous && previous.dir !== meta.dir) fs.rmSync(this.layout.dataset(previous.dir), { recursive: true, force: true });
  }

  nodes(datasetId: string, opts: { prefix?: string; maxLevel?: number } = {}): NodeRecord[] {
    const prefix = opts.prefix ?? 'r';
    const maxLevel = opts.maxLevel ?? 1_000;
    // key >= prefix AND key < prefix + '\x7f' selects the subtree by index range.
    const rows = this.db.prepare(
      `SELECT * FROM nodes WHERE dataset_id = ? AND key >= ? AND key < ? AND level <= ? ORDER BY level, key`,
    ).all(datasetId, prefix, prefix + '\x7f', maxLevel) as NodeRow[];
    return rows.map(rowToNode);
  }

  node(datasetId: string, key: string): NodeRecord | undefined {
    const row = this.db.prepare('SELECT * FROM nodes WHERE dataset_id = ? AND key = ?').get(datasetId, key) as NodeRow | undefined;
    return row ? rowToNode(row) : undefined;
  }

  /** Compressed payload of one node, as stored. */
  readNodePayload(datasetId: string, node: NodeRecord): Buffer {
    const fd = fs.openSync(this.nodesFile(datasetId), 'r');
    try {
      const buf = Buffer.allocUnsafe(node.byteSize);
      const n = fs.readSync(fd, buf, 0, node.byteSize, node.byteOffset);
      if (n !== node.byteSize) throw new Error(`Node ${node.key} of dataset ${datasetId} is truncated on disk`);
      return buf;
    } finally {
      fs.closeSync(fd);
    }
  }

  /** One node's points: its payload read, decompressed and decoded. */
  readNodePoints(datasetId: string, node: NodeRecord): PointChunk {
    return decodeStoredNode(this.readNodePayload(datasetId, node));
  }

  /** The same, decompressed on libuv's thread pool (a server keeps answering meanwhile). */
  readNodePointsAsync(datasetId: string, node: NodeRecord): Promise<PointChunk> {
    return decodeStoredNodeAsync(this.readNodePayload(datasetId, node));
  }

  /**
   * Datasets whose footprint meets `rect`, found by descending the overarching quadtree:
   * only cells that meet the rectangle and hold datasets at or below them are visited.
   */
  queryDatasets(frame: Frame, rect: Rect): DatasetMeta[] {
    const atCell = this.db.prepare('SELECT meta, fp_minx, fp_miny, fp_maxx, fp_maxy FROM datasets WHERE frame = ? AND quad_key = ?');
    const below = this.db.prepare('SELECT 1 FROM datasets WHERE frame = ? AND quad_key > ? AND quad_key < ? LIMIT 1');
    const out: DatasetMeta[] = [];
    const visit = (key: string): void => {
      for (const r of atCell.all(frame, key) as { meta: string; fp_minx: number; fp_miny: number; fp_maxx: number; fp_maxy: number }[]) {
        if (intersects([r.fp_minx, r.fp_miny, r.fp_maxx, r.fp_maxy], rect)) out.push(DatasetMetaSchema.parse(JSON.parse(r.meta)));
      }
      for (let q = 0; q < 4; q++) {
        const child = key + String(q);
        if (!intersects(cellRect(frame, child), rect)) continue;
        if (!below.get(frame, child + '\x2f', child + '4') && !atCell.get(frame, child)) continue;
        visit(child);
      }
    };
    visit('');
    return out;
  }

  /** Nodes of one dataset meeting a real-coordinate box, down to a level or a geometric error. */
  queryNodes(datasetId: string, box: { min: number[]; max: number[] }, opts: { maxLevel?: number; minGeometricError?: number } = {}): NodeRecord[] {
    const rows = this.db.prepare(
      `SELECT * FROM nodes WHERE dataset_id = ? AND maxx >= ? AND minx <= ? AND maxy >= ? AND miny <= ? AND maxz >= ? AND minz <= ?
         AND level <= ? ORDER BY level, key`,
    ).all(datasetId, box.min[0], box.max[0], box.min[1], box.max[1], box.min[2] ?? -Infinity, box.max[2] ?? Infinity,
      opts.maxLevel ?? 1000) as NodeRow[];
    const nodes = rows.map(rowToNode);
    if (opts.minGeometricError === undefined) return nodes;
    // Stop refining below nodes that are already fine enough: keep a node if its parent is coarser than asked.
    const byKey = new Map(nodes.map((n) => [n.key, n]));
    return nodes.filter((n) => {
      const parent = byKey.get(n.key.slice(0, -1));
      return n.level === 0 || !parent || parent.geometricError > opts.minGeometricError!;
    });
  }

  deleteDataset(id: string): void {
    const dir = this.datasetDir(id);
    this.db.prepare('DELETE FROM datasets WHERE id = ?').run(id);
    this.localWrites++;
    fs.rmSync(dir, { recursive: true, force: true });
  }

  /**
   * Node payloads of one dataset version, read through one file descriptor opened now: the reads stay on
   * this version even if the dataset is re-ingested meanwhile (the unlinked file stays readable).
   */
  openNodeReader(meta: DatasetMeta): { read(node: NodeRecord): Buffer; points(node: NodeRecord): PointChunk; close(): void } {
    const fd = fs.openSync(this.layout.nodesFile(meta.dir), 'r');
    let open = true;
    const read = (node: NodeRecord): Buffer => {
      const buf = Buffer.allocUnsafe(node.byteSize);
      const n = fs.readSync(fd, buf, 0, node.byteSize, node.byteOffset);
      if (n !== node.byteSize) throw new Error(`Node ${node.key} of dataset ${meta.id} is truncated on disk`);
      return buf;
    };
    return {
      read,
      points: (node) => decodeStoredNode(read(node)),
      close() {
        if (open) fs.closeSync(fd);
        open = false;
      },
    };
  }

  // ---- attribute layers -------------------------------------------------------------------------------

  /**
   * A fresh build id and private work folder for a layer being written (under `tmp/`, on the store's file
   * system, so publishing is a rename). The id starts with the pid: `cleanup` recognises dead writers.
   */
  beginLayer(name: string): { version: string; workDir: string } {
    if (!LAYER_NAME_RE.test(name)) throw new Error(`Invalid layer name "${name}": a lowercase letter, then up to 63 lowercase letters, digits, "_" or "-"`);
    const version = `${process.pid}-${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
    const workDir = this.layout.layerWork(version, name);
    fs.mkdirSync(workDir, { recursive: true });
    return { version, workDir };
  }

  /**
   * Publishes a layer built in `builtDir` (which holds `layer.bin`): the folder is renamed into the dataset
   * version's `layers/`, then the layer and node rows commit in one transaction, replacing a layer of the
   * same name; the replaced layer's folder is removed only after the commit. Fails (and leaves the store as
   * it was) when the dataset is gone or was re-ingested since the layer was computed.
   */
  publishLayer(builtDir: string, meta: LayerMeta, nodes: LayerNodeRecord[]): void {
    LayerMetaSchema.parse(meta);
    const current = (): DatasetMeta => {
      const ds = this.getDataset(meta.datasetId);
      if (!ds) throw new Error(`No dataset "${meta.datasetId}" in store ${this.root} (deleted while the layer was computed?)`);
      if (ds.dir !== meta.datasetDir) {
        throw new Error(`Dataset "${meta.datasetId}" was re-ingested while layer "${meta.name}" was computed (version ${meta.datasetDir.split('@')[1]} is no longer current); the layer was not stored`);
      }
      return ds;
    };
    current();
    fs.mkdirSync(this.layout.layers(meta.datasetDir), { recursive: true });
    const finalDir = this.layout.layer(meta.datasetDir, meta.name, meta.version);
    fs.renameSync(builtDir, finalDir);
    let previous: LayerMeta | undefined;
    try {
      const insertNode = this.db.prepare('INSERT INTO layer_nodes (dataset_id, layer, key, num_points, byte_offset, byte_size) VALUES (?, ?, ?, ?, ?, ?)');
      this.db.transaction(() => {
        current(); // again, under the write lock: a re-ingest cannot slip in between
        previous = this.getLayer(meta.datasetId, meta.name);
        this.db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(meta.datasetId, meta.name);
        this.db.prepare('INSERT INTO layers (dataset_id, name, version, dataset_dir, meta, run_id, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)')
          .run(meta.datasetId, meta.name, meta.version, meta.datasetDir, JSON.stringify(meta), meta.runId, meta.createdAt);
        for (const n of nodes) insertNode.run(meta.datasetId, meta.name, n.key, n.numPoints, n.byteOffset, n.byteSize);
      }).immediate();
      this.localWrites++;
    } catch (e) {
      fs.rmSync(finalDir, { recursive: true, force: true });
      throw e;
    }
    if (previous && previous.version !== meta.version) {
      fs.rmSync(this.layout.layer(meta.datasetDir, previous.name, previous.version), { recursive: true, force: true });
    }
  }

  /** The layers of a dataset's current version, by name. */
  listLayers(datasetId: string): LayerMeta[] {
    const ds = this.getDataset(datasetId);
    if (!ds) return [];
    const rows = this.db.prepare('SELECT meta FROM layers WHERE dataset_id = ? AND dataset_dir = ? ORDER BY name').all(datasetId, ds.dir) as { meta: string }[];
    return rows.map((r) => LayerMetaSchema.parse(JSON.parse(r.meta)));
  }

  getLayer(datasetId: string, name: string): LayerMeta | undefined {
    const row = this.db.prepare('SELECT l.meta FROM layers l JOIN datasets d ON d.id = l.dataset_id WHERE l.dataset_id = ? AND l.name = ? AND l.dataset_dir = json_extract(d.meta, \'$.dir\')')
      .get(datasetId, name) as { meta: string } | undefined;
    return row ? LayerMetaSchema.parse(JSON.parse(row.meta)) : undefined;
  }

  /** Folder of a layer's files. */
  layerDir(layer: LayerMeta): string {
    return this.layout.layer(layer.datasetDir, layer.name, layer.version);
  }

  /** A side-product file of a layer (e.g. its change regions), by product name; undefined when it has none. */
  layerProductFile(layer: LayerMeta, name: string): { file: string; mediaType: string } | undefined {
    const p = layer.products?.find((x) => x.name === name);
    return p && { file: layerProductIn(this.layerDir(layer), p.file), mediaType: p.mediaType };
  }

  /** A layer's `layer.bin`. */
  layerFile(layer: LayerMeta): string {
    return layerFileIn(this.layerDir(layer));
  }

  /** Byte range of a node's columns in `layer.bin`; undefined when the layer holds nothing for that node. */
  layerNodeRecord(layer: LayerMeta, key: string): LayerNodeRecord | undefined {
    const r = this.db.prepare('SELECT key, num_points, byte_offset, byte_size FROM layer_nodes WHERE dataset_id = ? AND layer = ? AND key = ?')
      .get(layer.datasetId, layer.name, key) as { key: string; num_points: number; byte_offset: number; byte_size: number } | undefined;
    return r ? { key: r.key, numPoints: r.num_points, byteOffset: r.byte_offset, byteSize: r.byte_size } : undefined;
  }

  layerNodeRecords(layer: LayerMeta): LayerNodeRecord[] {
    const rows = this.db.prepare('SELECT key, num_points, byte_offset, byte_size FROM layer_nodes WHERE dataset_id = ? AND layer = ? ORDER BY length(key), key')
      .all(layer.datasetId, layer.name) as { key: string; num_points: number; byte_offset: number; byte_size: number }[];
    return rows.map((r) => ({ key: r.key, numPoints: r.num_points, byteOffset: r.byte_offset, byteSize: r.byte_size }));
  }

  /** A node's layer payload as stored (brotli-compressed vpl1). */
  readLayerPayload(layer: LayerMeta, rec: LayerNodeRecord): Buffer {
    const fd = fs.openSync(this.layerFile(layer), 'r');
    try {
      const buf = Buffer.allocUnsafe(rec.byteSize);
      const n = fs.readSync(fd, buf, 0, rec.byteSize, rec.byteOffset);
      if (n !== rec.byteSize) throw new Error(`Layer ${layer.name} node ${rec.key} of dataset ${layer.datasetId} is truncated on disk`);
      return buf;
    } finally {
      fs.closeSync(fd);
    }
  }

  /**
   * The layer's columns for one node, one typed array per attribute with one value per point of the node
   * (in the node's stored order). A node the layer does not cover (outside its bbox, below its maxLevel)
   * gets columns full of no-data values and `covered: false`. Undefined when the dataset has no such node;
   * throws when it has no such layer.
   */
  layerNode(datasetId: string, layerName: string, key: string): { covered: boolean; count: number; attributes: Record<string, TypedArray> } | undefined {
    const layer = this.getLayer(datasetId, layerName);
    if (!layer) throw new Error(`No layer "${layerName}" on dataset "${datasetId}" in store ${this.root}`);
    const node = this.node(datasetId, key);
    if (!node) return undefined;
    const rec = this.layerNodeRecord(layer, key);
    if (rec) {
      const d = decodeStoredLayer(this.readLayerPayload(layer, rec));
      return { covered: true, count: d.count, attributes: d.attributes };
    }
    const attributes: Record<string, TypedArray> = {};
    for (const a of layer.attributes) attributes[a.name] = allocLayerColumn(a.type, node.numPoints).fill(a.noData === 'NaN' ? NaN : a.noData);
    return { covered: false, count: node.numPoints, attributes };
  }

  /** Removes a layer: its rows in one transaction, then its files. Returns false when there was none. */
  deleteLayer(datasetId: string, name: string): boolean {
    const layer = this.getLayer(datasetId, name);
    if (!layer) return false;
    this.db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(datasetId, name);
    this.localWrites++;
    fs.rmSync(this.layerDir(layer), { recursive: true, force: true });
    return true;
  }
}

interface NodeRow {
  key: string; level: number; num_points: number; byte_offset: number; byte_size: number;
  minx: number; miny: number; minz: number; maxx: number; maxy: number; maxz: number;
  spacing: number; geometric_error: number; child_mask: number;
}

function rowToNode(r: NodeRow): NodeRecord {
  return {
    key: r.key, level: r.level, numPoints: r.num_points, byteOffset: r.byte_offset, byteSize: r.byte_size,
    min: [r.minx, r.miny, r.minz], max: [r.maxx, r.maxy, r.maxz], spacing: r.spacing,
    geometricError: r.geometric_error, childMask: r.child_mask,
  };
}

function migrate(db: Database.Database): void {
  const version = db.pragma('user_version', { simple: true }) as number;
  for (let v = version; v < MIGRATIONS.length; v++) {
    db.transaction(() => {
      db.exec(MIGRATIONS[v]);
      db.pragma(`user_version = ${v + 1}`);
    })();
  }
}

/** Whether a process with this pid exists (owners of scratch files and jobs; EPERM: exists, not ours). */
export function processAlive(pid: number): boolean {
  if (pid === process.pid) return true;
  try {
    process.kill(pid, 0);
    return true;
  } catch (e) {
    return (e as NodeJS.ErrnoException).code === 'EPERM';
  }
}
