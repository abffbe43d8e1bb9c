import Database from 'better-sqlite3';
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import type { TypedArray } from '@vantage/las/types';
import { allocLayerColumn } from '@vantage/codec';
import type { PointChunk } from '@vantage/las/types';
import type { BlobStore } from '@vantage/storage';
import { moveInto, uploadFolder } from './blobs.ts';
import { LocalCopies } from './copies.ts';
import { StoreKeys, StoreLayout, decodeStoredLayer, decodeStoredNode, decodeStoredNodeAsync, layerFileIn, layerProductIn, nodesFileIn } from './files.ts';
import { openBackends, type ConnectOptions } from './connect.ts';
import { Collector, RECORD_GARBAGE, gcGraceSeconds, sqliteGc, sweepEverySeconds, type SweepOptions, type SweepResult } from './gc.ts';
import { layerPrefix, type RemoteCatalog } from './remote.ts';
import { syncReplica } from './replica.ts';
import { migrateSqliteCatalog } from './schema.ts';
import { DATASET_DIR_RE, DATASET_ID_RE } from './ids.ts';
import { LAYER_NAME_RE, LayerMetaSchema, layerFolderName, type LayerMeta, type LayerNodeRecord } from './layers.ts';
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

/** Stores this process connected to a storage backend or a shared catalog, by resolved root (see `Store.open`). */
const connected = new Map<string, Store>();

/**
 * A store is a folder: `catalog.sqlite` plus `datasets/<id>@<build>/nodes.bin` (the layout: files.ts).
 * A dataset becomes visible only when its folder is in place *and* its catalog rows commit,
 * so a killed ingest leaves at most an orphan folder that `open` cleans up.
 *
 * `Store.connect` opens the other configurations (cluster mode): payload files in a storage backend
 * (`storage`: their objects are uploaded before the catalog commit; an unpublished version's are removed a
 * grace period after it, by a sweep: gc.ts) and/or the catalog in
 * PostgreSQL (`db`). The metadata reads stay synchronous: with PostgreSQL they read `catalog-replica.sqlite`,
 * a local copy of the shared catalog that `refresh()` brings up to date (replica.ts) — after each of this
 * store's own writes, and whenever the caller asks (a change notification, an interval). The synchronous
 * payload readers and the paths (`layout.nodesFile(dir)`, `layerFile`, …) need the version's files in the
 * store folder: `materialize(id)` downloads them there once.
 */
export class Store {
  readonly root: string;
  readonly layout: StoreLayout;
  /** The embedded catalog, or in cluster mode the local replica of the PostgreSQL catalog (same schema). */
  readonly db: Database.Database;
  /** Where the payload files are: null for the store folder itself (the embedded default). */
  readonly storage: BlobStore | null;
  /** Catalog writes made through this connection (sqlite's data_version only counts other connections'). */
  localWrites = 0;
  /** The shared catalog, when in PostgreSQL (then `db` is its replica). */
  private readonly remote: RemoteCatalog | null;
  private readonly ownsStorage: boolean;
  /** False for a view (`open` on a connected root): the connected store closes the shared parts. */
  private readonly ownsRemote: boolean;
  /** Storage mode: the versions and layers whose files are in the store folder. */
  private readonly copies: LocalCopies | null;
  private refreshing: Promise<boolean> | null = null;
  private refreshAgain = false;
  /**
   * Storage mode: ms an unpublished version's objects stay readable (recorded as garbage at the commit, deleted
   * by a sweep once due: gc.ts); 0: removed right after the commit (always so without a storage backend).
   */
  readonly gcGraceMs: number;
  /** The sweeper of this store's garbage (a connected storage-backed store; a view has none). */
  private readonly collector: Collector | null;

  private constructor(root: string, db: Database.Database, o: { storage?: BlobStore | null; remote?: RemoteCatalog | null; ownsStorage?: boolean; ownsRemote?: boolean; copies?: LocalCopies | null; gcGraceMs?: number; collector?: Collector | null } = {}) {
    this.root = root;
    this.layout = new StoreLayout(root);
    this.db = db;
    this.storage = o.storage ?? null;
    this.remote = o.remote ?? null;
    this.ownsStorage = o.ownsStorage ?? false;
    this.ownsRemote = o.ownsRemote ?? true;
    this.copies = o.copies !== undefined ? o.copies : this.storage && new LocalCopies(this.layout, this.storage);
    this.gcGraceMs = this.storage ? o.gcGraceMs ?? 0 : 0;
    this.collector = o.collector ?? null;
  }

  /**
   * The embedded store (synchronous). On a folder this process has `connect`ed to a storage backend or a shared
   * catalog it is a view of that store instead (its own catalog connection; the backends shared, closed by the
   * connected store): the pipeline's stages and other synchronous callers open stores by folder.
   */
  static open(root: string, opts: { create?: boolean } = {}): Store {
    const c = connected.get(path.resolve(root));
    if (c) {
      return new Store(root, Store.openCatalogFile(root, c.db.name, false), { storage: c.storage, remote: c.remote, copies: c.copies, ownsRemote: false, gcGraceMs: c.gcGraceMs });
    }
    const layout = new StoreLayout(root);
    if (!fs.existsSync(layout.catalog) && fs.existsSync(layout.replica)) {
      // A cluster host's folder: an embedded catalog made here would be a second, diverging one.
      throw new Error(`Store folder ${root} belongs to a cluster host (it holds catalog-replica.sqlite, a copy of a PostgreSQL catalog): open it with Store.connect(root, { storage, db }) (--storage and --db)`);
    }
    const store = new Store(root, Store.openCatalogFile(root, new StoreLayout(root).catalog, opts.create ?? true));
    store.cleanup();
    return store;
  }

  /** A sqlite catalog file opened and migrated (the embedded catalog, or a replica). */
  private static openCatalogFile(root: string, dbPath: string, create: boolean): Database.Database {
    const layout = new StoreLayout(root);
    if (!create && !fs.existsSync(dbPath)) {
      throw new Error(`No Vantage store at ${root} (missing ${path.basename(dbPath)}); create one with "vantage ingest … --into ${root}"`);
    }
    fs.mkdirSync(layout.datasets, { recursive: true });
    fs.mkdirSync(layout.tmp, { recursive: true });
    const db = new Database(dbPath);
    db.pragma('journal_mode = WAL');
    db.pragma('synchronous = NORMAL');
    db.pragma('foreign_keys = ON');
    db.pragma('busy_timeout = 5000');
    migrateSqliteCatalog(db);
    return db;
  }

  /**
   * Opens any configuration: `storage` (a URL for `@vantage/storage`'s `openBlobStore`, or a BlobStore; an S3
   * URL is wrapped in its in-memory cache of immutable objects) and `db` (a `postgres://` URL: the shared
   * catalog, schema `catalog`, replicated into the store folder). Without either, the same as `open`. With a
   * storage backend the store sweeps due garbage and dead runs' leftovers now and every `sweepEveryS` (gc.ts).
   */
  static async connect(root: string, opts: ConnectOptions = {}): Promise<Store> {
    const create = opts.create ?? true;
    const b = await openBackends(root, opts);
    try {
      const gc = b.storage && { graceMs: gcGraceSeconds(opts.gcGraceS) * 1000, everyS: sweepEverySeconds(opts.sweepEveryS) };
      if (!b.remote) {
        const db = Store.openCatalogFile(root, b.catalogFile, create);
        const collector = b.storage && new Collector(sqliteGc(db), b.storage);
        const store = new Store(root, db, { storage: b.storage, ownsStorage: b.ownsStorage, gcGraceMs: gc?.graceMs, collector });
        store.cleanup();
        store.copies?.note(store.listDatasets(), (id) => store.listLayers(id));
        if (store.storage) connected.set(path.resolve(root), store);
        collector?.start(gc!.everyS);
        return store;
      }
      const collector = new Collector(b.remote.sql, b.storage!);
      const store = new Store(root, Store.openCatalogFile(root, new StoreLayout(root).replica, true), { storage: b.storage, remote: b.remote, ownsStorage: b.ownsStorage, gcGraceMs: gc!.graceMs, collector });
      await store.refresh();
      await b.remote.failDeadJobs(processAlive);
      store.cleanup();
      store.copies?.note(store.listDatasets(), (id) => store.listLayers(id));
      connected.set(path.resolve(root), store);
      collector.start(gc!.everyS);
      return store;
    } catch (e) {
      await b.close();
      throw e;
    }
  }

  /**
   * Closes the catalog (and, in cluster mode, the shared catalog's pool and the storage opened from a URL);
   * a connected storage-backed store first stops its sweeps (one in flight ends after its current prefix).
   */
  close(): Promise<void> {
    if (this.collector) {
      if (connected.get(path.resolve(this.root)) === this) connected.delete(path.resolve(this.root));
      const collector = this.collector;
      return collector.stop().then(() => this.closeNow());
    }
    return this.closeNow();
  }

  private closeNow(): Promise<void> {
    this.db.close();
    if (connected.get(path.resolve(this.root)) === this) connected.delete(path.resolve(this.root));
    if (!(this.remote && this.ownsRemote) && !this.ownsStorage) return Promise.resolve();
    return Promise.all([this.ownsRemote ? this.remote?.sql.close() : undefined, this.ownsStorage ? this.storage?.close() : undefined]).then(() => {});
  }

  /**
   * Brings the metadata reads up to date with the shared catalog (cluster mode; one read when nothing changed):
   * another host's publication becomes visible whole, removed versions go, with their local copies. True when
   * something changed. The embedded catalog needs none (sqlite shows other processes' commits): false.
   */
  async refresh(): Promise<boolean> {
    if (!this.remote) return false;
    if (this.refreshing) {
      // A sync in flight may have read the catalog before the caller's write: one more after it.
      this.refreshAgain = true;
      return this.refreshing;
    }
    const run = async (): Promise<boolean> => {
      let changed = false;
      do {
        this.refreshAgain = false;
        const r = await syncReplica(this.db, this.remote!);
        if (!r.changed) continue;
        changed = true;
        this.localWrites++;
        for (const dir of r.droppedDatasets) this.copies?.dropVersion(dir);
        for (const l of r.droppedLayers) this.copies?.dropLayer(l);
      } while (this.refreshAgain);
      return changed;
    };
    this.refreshing = run().finally(() => { this.refreshing = null; });
    return this.refreshing;
  }

  /**
   * Deletes what is due (storage mode, gc.ts): unpublished versions' and layers' objects whose grace has passed,
   * then objects under the scratch prefixes older than a day. Safe beside other processes' sweeps (a prefix is
   * taken by one). A connected store runs it by itself every `sweepEveryS`; nothing to do without a backend.
   */
  async sweep(o: SweepOptions = {}): Promise<SweepResult> {
    if (!this.collector) return { deleted: [], kept: [], failed: [], orphans: 0 };
    return this.collector.sweep(o);
  }

  /** When an unpublication's objects are due (ms since the epoch), or 0: removed right after the commit. */
  private garbageDue(): number {
    return this.gcGraceMs > 0 ? Date.now() + this.gcGraceMs : 0;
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

  /**
   * Job ids start with the pid, so a dead job is recognised; they double as the build folder suffix. (In
   * cluster mode the job rows are in the shared catalog with their host: `connect` fails this host's dead ones.)
   */
  async beginJob(datasetId: string, inputs: string[]): Promise<string> {
    const id = `${process.pid}-${Date.now().toString(36)}-${Math.random().toString(36).slice(2, 8)}`;
    if (this.remote) {
      await this.remote.beginJob(id, datasetId, inputs);
      return id;
    }
    this.db.prepare("INSERT INTO ingest_jobs (id, dataset_id, inputs, state, started_at) VALUES (?, ?, ?, 'running', ?)")
      .run(id, datasetId, JSON.stringify(inputs), new Date().toISOString());
    return id;
  }

  async finishJob(jobId: string, error?: string): Promise<void> {
    if (this.remote) return this.remote.finishJob(jobId, error);
    this.db.prepare('UPDATE ingest_jobs SET state = ?, error = ?, finished_at = ? WHERE id = ?')
      .run(error ? 'failed' : 'done', error ?? null, new Date().toISOString(), jobId);
  }

  /**
   * Publishes a finished dataset: moves its built folder into place, then commits the catalog rows
   * in one transaction. An existing dataset of the same id is replaced only after the new one is complete.
   * With a storage backend the folder's files are uploaded first (a failed upload publishes nothing), the
   * folder becomes this host's local copy after the commit, and the replaced version's objects go last.
   */
  async publishDataset(builtDir: string, meta: DatasetMeta, nodes: NodeRecord[]): Promise<void> {
    DatasetMetaSchema.parse(meta);
    if (this.storage) return this.publishDatasetObjects(builtDir, meta, nodes);
    const finalDir = this.layout.dataset(meta.dir);
    const previous = this.getDataset(meta.id);
    fs.renameSync(builtDir, finalDir);
    this.commitDataset(meta, nodes);
    // Only after the commit: the replaced version's files go.
    if (previous && previous.dir !== meta.dir) fs.rmSync(this.layout.dataset(previous.dir), { recursive: true, force: true });
  }

  private async publishDatasetObjects(builtDir: string, meta: DatasetMeta, nodes: NodeRecord[]): Promise<void> {
    const storage = this.storage!;
    const prefix = StoreKeys.dataset(meta.dir);
    await uploadFolder(storage, builtDir, prefix);
    let previous: DatasetMeta | undefined;
    const due = this.garbageDue();
    try {
      if (this.remote) {
        previous = await this.remote.publishDataset(meta, nodes, due);
      } else {
        previous = this.getDataset(meta.id);
        this.commitDataset(meta, nodes, due);
      }
    } catch (e) {
      await storage.deletePrefix(prefix).catch(() => {});
      throw e;
    }
    // The built folder becomes this host's copy (committed already: a failure here only costs the copy).
    try {
      moveInto(builtDir, this.layout.dataset(meta.dir));
      this.copies!.addVersion(meta.dir);
    } catch {
      fs.rmSync(builtDir, { recursive: true, force: true });
    }
    await this.afterCommit();
    if (previous && previous.dir !== meta.dir) await this.removeVersion(previous.dir, due > 0);
  }

  /**
   * After a committed write: the replica catches up. A failure here does not undo the write (others see it),
   * so it is reported, not thrown; the next refresh shows it.
   */
  private async afterCommit(): Promise<void> {
    await this.refresh().catch((e: Error) => console.warn(`vantage store: committed, but the catalog copy of ${this.root} did not refresh (the next refresh will): ${e.message}`));
  }

  /**
   * A removed version's local copy and objects (after the commit that removed its rows). `deferred`: the
   * commit recorded the objects as garbage, a sweep deletes them once due (gc.ts). A failure leaves
   * unreferenced objects (reported): the write itself stands.
   */
  private async removeVersion(dir: string, deferred = false): Promise<void> {
    this.copies?.dropVersion(dir);
    if (deferred) return;
    await this.storage?.deletePrefix(StoreKeys.dataset(dir))
      .catch((e: Error) => console.warn(`vantage store: objects under ${StoreKeys.dataset(dir)} in ${this.storage!.url} were not all removed (nothing refers to them): ${e.message}`));
  }

  /**
   * The embedded catalog's rows of a publication, in one transaction. `due` (storage mode): the replaced
   * version's objects are recorded as garbage due then, in the same transaction.
   */
  private commitDataset(meta: DatasetMeta, nodes: NodeRecord[], due = 0): void {
    const insertNode = this.db.prepare(
      `INSERT INTO nodes (dataset_id, key, level, num_points, byte_offset, byte_size, minx, miny, minz, maxx, maxy, maxz, spacing, geometric_error, child_mask)
       VALUES (@ds, @key, @level, @numPoints, @byteOffset, @byteSize, @minx, @miny, @minz, @maxx, @maxy, @maxz, @spacing, @geometricError, @childMask)`,
    );
    const tx = this.db.transaction(() => {
      if (due) {
        const previous = this.getDataset(meta.id);
        if (previous && previous.dir !== meta.dir) this.db.prepare(RECORD_GARBAGE).run(StoreKeys.dataset(previous.dir), due);
      }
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

  /** Compressed payload of one node, as stored (with a storage backend: from the version's local copy, `materialize`). */
  readNodePayload(datasetId: string, node: NodeRecord): Buffer {
    const file = this.nodesFile(datasetId);
    if (this.storage) this.assertLocal(file, datasetId);
    const fd = fs.openSync(file, 'r');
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
  async readNodePointsAsync(datasetId: string, node: NodeRecord): Promise<PointChunk> {
    return decodeStoredNodeAsync(this.storage ? await this.readNodePayloadAsync(datasetId, node) : this.readNodePayload(datasetId, node));
  }

  /**
   * Compressed payload of one node, through the storage backend (the store folder's file without one; this
   * host's copy once materialised). `dataset`: an id, or the version's meta a caller holds (no catalog read:
   * the tile server's hot path). With an S3 cache the buffer is shared with the cache: do not modify it.
   */
  async readNodePayloadAsync(dataset: string | DatasetMeta, node: NodeRecord): Promise<Buffer> {
    const meta = this.metaOf(dataset);
    const what = `Node ${node.key} of dataset ${meta.id}`;
    if (this.storage && !this.copies!.hasVersion(meta.dir)) return this.storage.getRange(StoreKeys.nodes(meta.dir), node.byteOffset, node.byteSize);
    return readRange(this.layout.nodesFile(meta.dir), node.byteOffset, node.byteSize, what);
  }

  /** A layer's node payload as stored (brotli-compressed vpl1), through the storage backend. */
  async readLayerPayloadAsync(layer: LayerMeta, rec: LayerNodeRecord): Promise<Buffer> {
    if (this.storage && !this.copies!.hasLayer(layer)) {
      return this.storage.getRange(StoreKeys.layerFile(layer.datasetDir, layer.name, layer.version), rec.byteOffset, rec.byteSize);
    }
    return readRange(this.layerFile(layer), rec.byteOffset, rec.byteSize, `Layer ${layer.name} node ${rec.key} of dataset ${layer.datasetId}`);
  }

  /** The dataset version's thumbnail (`DatasetMeta.thumbnail`); null when it has none (or there is no such dataset). */
  async readThumbnailAsync(dataset: string | DatasetMeta): Promise<Buffer | null> {
    const meta = typeof dataset === 'string' ? this.getDataset(dataset) : dataset;
    if (!meta?.thumbnail) return null;
    try {
      if (this.storage && !this.copies!.hasVersion(meta.dir)) return await this.storage.get(StoreKeys.thumbnail(meta.dir));
      return await fs.promises.readFile(this.layout.thumbnailFile(meta.dir));
    } catch (e) {
      // By name: @vantage/storage (and the AWS SDK under it) is loaded only by a store that has a backend.
      if ((e as Error).name === 'BlobNotFoundError' || (e as NodeJS.ErrnoException).code === 'ENOENT') return null;
      throw e;
    }
  }

  /**
   * Makes the current version of a dataset local (storage mode): its files and its layers' downloaded into the
   * store folder's layout (`datasets/<id>@<build>/…`), each folder whole or not at all, once; after it the
   * synchronous readers and paths (`openNodeReader`, `readNodePayload`, `layerFile`, `layout.nodesFile(dir)`)
   * work as on the embedded store. Without a storage backend the files are local already.
   */
  async materialize(datasetId: string): Promise<void> {
    if (!this.copies) return;
    const meta = this.getDataset(datasetId);
    if (!meta) throw new Error(`No dataset "${datasetId}" in store ${this.root}`);
    return this.copies.materialize(meta, this.listLayers(datasetId), () => this.getDataset(meta.id)?.dir === meta.dir);
  }

  private metaOf(dataset: string | DatasetMeta): DatasetMeta {
    if (typeof dataset !== 'string') return dataset;
    const meta = this.getDataset(dataset);
    if (!meta) throw new Error(`No dataset "${dataset}" in store ${this.root}`);
    return meta;
  }

  /** A clear error where a synchronous reader wants a version's file that was not materialised on this host. */
  private assertLocal(file: string, datasetId: string): void {
    if (!fs.existsSync(file)) {
      throw new Error(`Dataset "${datasetId}" is not on this host yet (its files are in ${this.storage!.url}): await store.materialize("${datasetId}") before reading it synchronously`);
    }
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

  /** Removes a dataset: its rows (nodes and layers cascade) in one transaction, then its files. */
  async deleteDataset(id: string): Promise<void> {
    if (this.remote) await this.refresh();
    const dir = this.datasetDir(id);
    if (!this.storage) {
      this.db.prepare('DELETE FROM datasets WHERE id = ?').run(id);
      this.localWrites++;
      fs.rmSync(dir, { recursive: true, force: true });
      return;
    }
    let removed: DatasetMeta | undefined;
    const due = this.garbageDue();
    if (this.remote) {
      removed = await this.remote.deleteDataset(id, due);
      await this.afterCommit();
    } else {
      removed = this.db.transaction(() => {
        const r = this.getDataset(id);
        this.db.prepare('DELETE FROM datasets WHERE id = ?').run(id);
        if (due && r) this.db.prepare(RECORD_GARBAGE).run(StoreKeys.dataset(r.dir), due);
        return r;
      }).immediate();
      this.localWrites++;
    }
    if (removed) await this.removeVersion(removed.dir, due > 0);
  }

  /**
   * Node payloads of one dataset version, read through one file descriptor opened now: the reads stay on
   * this version even if the dataset is re-ingested meanwhile (the unlinked file stays readable).
   */
  openNodeReader(meta: DatasetMeta): { read(node: NodeRecord): Buffer; points(node: NodeRecord): PointChunk; close(): void } {
    if (this.storage) this.assertLocal(this.layout.nodesFile(meta.dir), meta.id);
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
  async publishLayer(builtDir: string, meta: LayerMeta, nodes: LayerNodeRecord[]): Promise<void> {
    LayerMetaSchema.parse(meta);
    const check = (ds: DatasetMeta | undefined): DatasetMeta => {
      if (!ds) throw new Error(`No dataset "${meta.datasetId}" in store ${this.root} (deleted while the layer was computed?)`);
      if (ds.dir !== meta.datasetDir) {
        throw new Error(`Dataset "${meta.datasetId}" was re-ingested while layer "${meta.name}" was computed (version ${meta.datasetDir.split('@')[1]} is no longer current); the layer was not stored`);
      }
      return ds;
    };
    if (this.storage) return this.publishLayerObjects(builtDir, meta, nodes, check);
    check(this.getDataset(meta.datasetId));
    fs.mkdirSync(this.layout.layers(meta.datasetDir), { recursive: true });
    const finalDir = this.layout.layer(meta.datasetDir, meta.name, meta.version);
    fs.renameSync(builtDir, finalDir);
    let previous: LayerMeta | undefined;
    try {
      previous = this.commitLayer(meta, nodes, check);
    } catch (e) {
      fs.rmSync(finalDir, { recursive: true, force: true });
      throw e;
    }
    if (previous && previous.version !== meta.version) {
      fs.rmSync(this.layout.layer(meta.datasetDir, previous.name, previous.version), { recursive: true, force: true });
    }
  }

  /**
   * The embedded catalog's rows of a layer publication, in one transaction; returns the replaced layer. `due`
   * (storage mode): the replaced layer's objects are recorded as garbage due then, in the same transaction.
   */
  private commitLayer(meta: LayerMeta, nodes: LayerNodeRecord[], check: (ds: DatasetMeta | undefined) => DatasetMeta, due = 0): LayerMeta | undefined {
    let previous: LayerMeta | undefined;
    const insertNode = this.db.prepare('INSERT INTO layer_nodes (dataset_id, layer, key, num_points, byte_offset, byte_size) VALUES (?, ?, ?, ?, ?, ?)');
    this.db.transaction(() => {
      check(this.getDataset(meta.datasetId)); // again, under the write lock: a re-ingest cannot slip in between
      previous = this.getLayer(meta.datasetId, meta.name);
      if (due && previous && previous.version !== meta.version) this.db.prepare(RECORD_GARBAGE).run(layerPrefix(previous), due);
      this.db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(meta.datasetId, meta.name);
      this.db.prepare('INSERT INTO layers (dataset_id, name, version, dataset_dir, meta, run_id, created_at) VALUES (?, ?, ?, ?, ?, ?, ?)')
        .run(meta.datasetId, meta.name, meta.version, meta.datasetDir, JSON.stringify(meta), meta.runId, meta.createdAt);
      for (const n of nodes) insertNode.run(meta.datasetId, meta.name, n.key, n.numPoints, n.byteOffset, n.byteSize);
    }).immediate();
    this.localWrites++;
    return previous;
  }

  /** `publishLayer` with a storage backend: upload, commit (the dataset checked again under the write lock), local copy, old objects. */
  private async publishLayerObjects(builtDir: string, meta: LayerMeta, nodes: LayerNodeRecord[], check: (ds: DatasetMeta | undefined) => DatasetMeta): Promise<void> {
    const storage = this.storage!;
    if (!this.remote) check(this.getDataset(meta.datasetId));
    const prefix = StoreKeys.layer(meta.datasetDir, meta.name, meta.version);
    let previous: LayerMeta | undefined;
    const due = this.garbageDue();
    try {
      await uploadFolder(storage, builtDir, prefix);
      try {
        if (this.remote) {
          previous = await this.remote.publishLayer(meta, nodes, check, due);
        } else {
          previous = this.commitLayer(meta, nodes, check, due);
        }
      } catch (e) {
        await storage.deletePrefix(prefix).catch(() => {});
        throw e;
      }
    } catch (e) {
      fs.rmSync(builtDir, { recursive: true, force: true });
      throw e;
    }
    // This host's copy of the dataset version (if it has one) gets the layer's folder; else it is not needed.
    if (fs.existsSync(this.layout.dataset(meta.datasetDir))) {
      moveInto(builtDir, this.layerDir(meta));
      this.copies!.addLayer(meta);
    } else {
      fs.rmSync(builtDir, { recursive: true, force: true });
    }
    await this.afterCommit();
    if (previous && previous.version !== meta.version) await this.removeLayerFiles(previous, due > 0);
  }

  /**
   * A removed layer publication's local copy and objects (after the commit that removed its rows; `deferred`:
   * the commit recorded them as garbage, a sweep deletes them once due).
   */
  private async removeLayerFiles(layer: LayerMeta, deferred = false): Promise<void> {
    if (this.copies) this.copies.dropLayer(layer);
    else fs.rmSync(this.layerDir(layer), { recursive: true, force: true });
    if (deferred) return;
    const prefix = layerPrefix(layer);
    await this.storage?.deletePrefix(prefix)
      .catch((e: Error) => console.warn(`vantage store: objects under ${prefix} in ${this.storage!.url} were not all removed (nothing refers to them): ${e.message}`));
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
  async deleteLayer(datasetId: string, name: string): Promise<boolean> {
    let layer: LayerMeta | undefined;
    const due = this.garbageDue();
    if (this.remote) {
      layer = await this.remote.deleteLayer(datasetId, name, due);
      if (!layer) return false;
      await this.afterCommit();
    } else if (due) {
      layer = this.db.transaction(() => {
        const l = this.getLayer(datasetId, name);
        if (l) {
          this.db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(datasetId, name);
          this.db.prepare(RECORD_GARBAGE).run(layerPrefix(l), due);
        }
        return l;
      }).immediate();
      if (!layer) return false;
      this.localWrites++;
    } else {
      layer = this.getLayer(datasetId, name);
      if (!layer) return false;
      this.db.prepare('DELETE FROM layers WHERE dataset_id = ? AND name = ?').run(datasetId, name);
      this.localWrites++;
    }
    if (this.storage) await this.removeLayerFiles(layer, due > 0);
    else fs.rmSync(this.layerDir(layer), { recursive: true, force: true });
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

/** `length` bytes at `offset` of a local file (asynchronously); fewer is an error naming `what`. */
async function readRange(file: string, offset: number, length: number, what: string): Promise<Buffer> {
  const fh = await fs.promises.open(file, 'r');
  try {
    const buf = Buffer.allocUnsafe(length);
    const { bytesRead } = await fh.read(buf, 0, length, offset);
    if (bytesRead !== length) throw new Error(`${what} is truncated on disk`);
    return buf;
  } finally {
    await fh.close();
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
