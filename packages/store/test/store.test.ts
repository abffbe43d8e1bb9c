/**
 * The store's behaviour, the same suite on the embedded default (files + catalog.sqlite, `Store.open`) and on
 * cluster mode (`Store.connect`: payloads in SeaweedFS through S3, the catalog in PostgreSQL, both started here
 * on free loopback ports and stopped in afterAll): publish / list / query / delete, layers, atomic publication,
 * payload reads, materialize. Then what only cluster mode has: two stores (two hosts' folders) on one database
 * and bucket, a failing upload, readers refreshing during a publication; and old catalog.sqlite files.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import Database from 'better-sqlite3';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, startSeaweedfs, type RunningPostgres, type SeaweedfsService } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { openSql } from '@vantage/sql';
import { openBlobStore, type BlobStore } from '@vantage/storage';
import { Store, StoreKeys, encodeLayerNode, type DatasetMeta, type LayerMeta, type LayerNodeRecord, type NodeRecord } from '../src/index.ts';
import { CATALOG_MIGRATIONS } from '../src/schema.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-store-'));
const srcDir = path.join(tmp, 'src');
let src: Store;
let srcMeta: DatasetMeta;
let srcNodes: NodeRecord[];
let sw: SeaweedfsService | undefined;
let pg: RunningPostgres | undefined;
let dbSeq = 0;

beforeAll(async () => {
  // The source of the datasets published below: one real file ingested into an embedded store.
  srcMeta = (await ingest(srcDir, [sharedData('laspy/simple1_4.las')], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 })).dataset;
  src = Store.open(srcDir, { create: false });
  srcMeta = src.getDataset('simple')!; // as the catalog returns it (the schema's fields)
  srcNodes = src.nodes('simple');
  [sw, pg] = await Promise.all([startSeaweedfs({ dir: path.join(tmp, 'sw') }), startPostgres({ dir: path.join(tmp, 'pg') })]);
  Object.assign(process.env, sw.env);
}, 150_000);

afterAll(async () => {
  await src?.close();
  await Promise.all([sw?.stop(), pg?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
});

/** A copy of the source dataset's built folder (what an ingest hands to publishDataset), as version `build`. */
function builtCopy(store: Store, id: string, build: string): { dir: string; meta: DatasetMeta } {
  const dir = store.makeWorkDir(`test-${id}-${build}`);
  fs.cpSync(src.layout.dataset(srcMeta.dir), dir, { recursive: true });
  return { dir, meta: { ...srcMeta, id, dir: `${id}@${build}`, createdAt: new Date().toISOString() } };
}

const srcPayload = (n: NodeRecord): Buffer => src.readNodePayload('simple', n);

/** A layer written by hand into the store's work folder: `value` (f32) = index in node + `shift`. */
function buildLayer(store: Store, meta: DatasetMeta, name: string, shift: number): { workDir: string; meta: LayerMeta; nodes: LayerNodeRecord[] } {
  const { version, workDir } = store.beginLayer(name);
  const recs: LayerNodeRecord[] = [];
  const parts: Buffer[] = [];
  let at = 0;
  for (const n of srcNodes.filter((x) => x.numPoints > 0)) {
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, { value: new Float32Array(n.numPoints).map((_, i) => i + shift) }));
    parts.push(br);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length;
  }
  fs.writeFileSync(path.join(workDir, 'layer.bin'), Buffer.concat(parts));
  return {
    workDir, nodes: recs,
    meta: {
      datasetId: meta.id, name, version, datasetDir: meta.dir, attributes: [{ name: 'value', type: 'f32', noData: 'NaN', min: shift, max: 1e6 }],
      pointCount: meta.pointCount, nodeCount: recs.length, bytes: at, selection: {}, runId: 'test', createdAt: new Date().toISOString(),
    },
  };
}

interface Config {
  name: string;
  cluster: boolean;
  /** A store on a fresh folder; cluster stores of one `shared` key share the database and bucket. */
  open(shared: string, host: string, o?: { storage?: BlobStore }): Promise<Store>;
}

const dbs = new Map<string, string>();
async function clusterTargets(shared: string): Promise<{ db: string; storage: string }> {
  if (!dbs.has(shared)) dbs.set(shared, await pg!.database(`store${++dbSeq}`));
  // One bucket, a prefix per store (SeaweedFS gives each bucket its own volumes: many buckets exhaust them).
  return { db: dbs.get(shared)!, storage: sw!.storageUrl('stores', `cluster/${shared}`) };
}

const configs: Config[] = [
  { name: 'embedded (files + catalog.sqlite)', cluster: false, open: async (shared) => Store.open(path.join(tmp, `emb-${shared}`)) },
  {
    // Payloads in a bucket, the catalog a local sqlite file (no replica: sqlite shows the commits).
    name: 'catalog.sqlite + SeaweedFS', cluster: true,
    // gcGraceS 0: objects go at the commit (the deferred deletion of the default grace: gc.test.ts).
    open: async (shared, host, o = {}) => Store.connect(path.join(tmp, `mix-${shared}-${host}`), { storage: o.storage ?? sw!.storageUrl('stores', `mix/${shared}/${host}`), gcGraceS: 0 }),
  },
  {
    name: 'cluster (SeaweedFS + PostgreSQL)', cluster: true,
    open: async (shared, host, o = {}) => {
      const t = await clusterTargets(shared);
      return Store.connect(path.join(tmp, `cl-${shared}-${host}`), { db: t.db, storage: o.storage ?? t.storage, gcGraceS: 0 });
    },
  },
];

describe.each(configs)('store on $name', (cfg) => {
  it('publishes, lists, queries, reads and deletes a dataset', async () => {
    const s = await cfg.open('basic', 'a');
    try {
      expect(s.storage === null).toBe(!cfg.cluster);
      const { dir, meta } = builtCopy(s, 'one', '1-aaa');
      await s.publishDataset(dir, meta, srcNodes);
      expect(fs.existsSync(dir)).toBe(false);
      expect(s.listDatasets().map((d) => d.id)).toEqual(['one']);
      expect(s.getDataset('one')).toEqual(meta);
      expect(s.nodes('one')).toEqual(srcNodes);
      expect(s.node('one', 'r')).toEqual(src.node('simple', 'r'));
      const box = { min: srcMeta.min, max: [(srcMeta.min[0] + srcMeta.max[0]) / 2, srcMeta.max[1], srcMeta.max[2]] };
      expect(s.queryNodes('one', box)).toEqual(src.queryNodes('simple', box));
      expect(s.queryDatasets(meta.frame, meta.footprint).map((d) => d.id)).toEqual(['one']);
      for (const n of srcNodes.slice(0, 5)) expect((await s.readNodePayloadAsync('one', n)).equals(srcPayload(n))).toBe(true);
      const thumb = await s.readThumbnailAsync('one');
      expect(thumb && thumb.equals(fs.readFileSync(src.layout.thumbnailFile(srcMeta.dir)))).toBe(!!srcMeta.thumbnail);
      // A re-publication replaces the version whole; the old one's files go after the commit.
      const again = builtCopy(s, 'one', '2-bbb');
      await s.publishDataset(again.dir, again.meta, srcNodes);
      expect(s.getDataset('one')!.dir).toBe('one@2-bbb');
      expect(fs.existsSync(s.layout.dataset('one@1-aaa'))).toBe(false);
      if (s.storage) expect(await s.storage.head(StoreKeys.nodes('one@1-aaa'))).toBeNull();
      await s.deleteDataset('one');
      expect(s.listDatasets()).toEqual([]);
      expect(s.nodes('one')).toEqual([]);
      expect(fs.existsSync(s.layout.dataset('one@2-bbb'))).toBe(false);
      if (s.storage) expect(await s.storage.head(StoreKeys.nodes('one@2-bbb'))).toBeNull();
      await expect(s.deleteDataset('one')).rejects.toThrow(/No dataset "one"/);
    } finally { await s.close(); }
  }, 60_000);

  it('publishes, reads, replaces and deletes layers', async () => {
    const s = await cfg.open('layers', 'a');
    try {
      const { dir, meta } = builtCopy(s, 'lay', '1-aaa');
      await s.publishDataset(dir, meta, srcNodes);
      const l1 = buildLayer(s, meta, 'alpha', 0);
      await s.publishLayer(l1.workDir, l1.meta, l1.nodes);
      expect(s.listLayers('lay').map((l) => l.name)).toEqual(['alpha']);
      const rec = s.layerNodeRecord(l1.meta, l1.nodes[0].key)!;
      expect(rec).toEqual(l1.nodes[0]);
      const want = fs.readFileSync(path.join(s.layerDir(l1.meta), 'layer.bin')).subarray(rec.byteOffset, rec.byteOffset + rec.byteSize);
      expect((await s.readLayerPayloadAsync(l1.meta, rec)).equals(want)).toBe(true);
      const l2 = buildLayer(s, meta, 'alpha', 7);
      await s.publishLayer(l2.workDir, l2.meta, l2.nodes);
      expect(s.getLayer('lay', 'alpha')!.version).toBe(l2.meta.version);
      expect(fs.existsSync(s.layerDir(l1.meta))).toBe(false);
      if (s.storage) expect(await s.storage.head(StoreKeys.layerFile(meta.dir, 'alpha', l1.meta.version))).toBeNull();
      expect(Array.from(s.layerNode('lay', 'alpha', l2.nodes[0].key)!.attributes.value as Float32Array).slice(0, 3)).toEqual([7, 8, 9]);
      // A layer computed on another version is refused and leaves nothing.
      const stale = buildLayer(s, { ...meta, dir: 'lay@0-old' }, 'stale', 0);
      await expect(s.publishLayer(stale.workDir, stale.meta, stale.nodes)).rejects.toThrow(/re-ingested/);
      expect(s.getLayer('lay', 'stale')).toBeUndefined();
      if (s.storage) expect(await s.storage.head(StoreKeys.layerFile('lay@0-old', 'stale', stale.meta.version))).toBeNull();
      expect(await s.deleteLayer('lay', 'alpha')).toBe(true);
      expect(await s.deleteLayer('lay', 'alpha')).toBe(false);
      expect(s.listLayers('lay')).toEqual([]);
      if (s.storage) expect(await s.storage.head(StoreKeys.layerFile(meta.dir, 'alpha', l2.meta.version))).toBeNull();
    } finally { await s.close(); }
  }, 60_000);

  it('a failed publication publishes nothing', async () => {
    const s = await cfg.open('fail', 'a');
    try {
      const { dir, meta } = builtCopy(s, 'bad', '1-aaa');
      // The catalog refuses a row (a node key twice: the primary key) after the files are in place.
      await expect(s.publishDataset(dir, meta, [...srcNodes, srcNodes[0]])).rejects.toThrow();
      expect(s.getDataset('bad')).toBeUndefined();
      expect(s.nodes('bad')).toEqual([]);
      if (s.storage) {
        const left: string[] = [];
        for await (const o of s.storage.list(StoreKeys.dataset(meta.dir))) left.push(o.key);
        expect(left).toEqual([]);
      }
    } finally { await s.close(); }
  }, 60_000);
});

/** The storage a test hands to a store, failing the upload of `nodes.bin` (a test double over the real bucket). */
function failingNodesUpload(inner: BlobStore): BlobStore {
  return new Proxy(inner, {
    get(target, prop, recv) {
      if (prop === 'putFile') {
        return async (key: string, file: string) => {
          if (key.endsWith('/nodes.bin')) throw new Error('injected: upload of nodes.bin failed');
          return target.putFile(key, file);
        };
      }
      const v = Reflect.get(target, prop, recv);
      return typeof v === 'function' ? v.bind(target) : v;
    },
  });
}

describe('cluster mode: two hosts on one PostgreSQL catalog and one bucket', () => {
  const cluster = configs[2];

  it('one host publishes, the other sees it after refresh, reads the same bytes, materialises it', async () => {
    const a = await cluster.open('two', 'a');
    let b = await cluster.open('two', 'b');
    try {
      expect(b.listDatasets()).toEqual([]);
      const { dir, meta } = builtCopy(a, 'shared', '1-aaa');
      await a.publishDataset(dir, meta, srcNodes);
      const l = buildLayer(a, meta, 'marks', 3);
      await a.publishLayer(l.workDir, l.meta, l.nodes);
      expect(b.getDataset('shared')).toBeUndefined();
      expect(await b.refresh()).toBe(true);
      expect(await b.refresh()).toBe(false);
      expect(b.getDataset('shared')).toEqual(meta);
      expect(b.nodes('shared')).toEqual(srcNodes);
      expect(b.listLayers('shared').map((x) => x.version)).toEqual([l.meta.version]);
      for (const n of srcNodes) expect((await b.readNodePayloadAsync('shared', n)).equals(srcPayload(n))).toBe(true);
      // Synchronous readers need the files on this host: a clear error first, then materialize.
      expect(() => b.readNodePayload('shared', srcNodes[0])).toThrow(/not on this host yet.*materialize\("shared"\)/);
      expect(fs.existsSync(b.layout.nodesFile(meta.dir))).toBe(false);
      await Promise.all([b.materialize('shared'), b.materialize('shared')]);
      expect(fs.readFileSync(b.layout.nodesFile(meta.dir)).equals(fs.readFileSync(src.layout.nodesFile(srcMeta.dir)))).toBe(true);
      const reader = b.openNodeReader(b.getDataset('shared')!);
      try {
        for (const n of srcNodes) expect(reader.read(n).equals(srcPayload(n))).toBe(true);
      } finally { reader.close(); }
      const key = l.nodes[0].key;
      expect(b.layerNode('shared', 'marks', key)).toEqual(a.layerNode('shared', 'marks', key));
      expect(fs.readdirSync(b.layout.tmp)).toEqual([]);
      // The host's copy outlives its process: a new store on the folder reads it without downloading again.
      await b.close();
      b = await cluster.open('two', 'b');
      expect(b.readNodePayload('shared', srcNodes[1]).equals(srcPayload(srcNodes[1]))).toBe(true);
      expect((await b.readLayerPayloadAsync(l.meta, l.nodes[0])).equals(await a.readLayerPayloadAsync(l.meta, l.nodes[0]))).toBe(true);
      // Synchronous callers that open the store by folder (the pipeline's stages) get a view of the connected one:
      // the replica's reads, this host's copies, writes to the shared catalog; closing it leaves the store open.
      const view = Store.open(b.root, { create: false });
      try {
        expect(view.getDataset('shared')).toEqual(meta);
        expect(view.readNodePayload('shared', srcNodes[0]).equals(srcPayload(srcNodes[0]))).toBe(true);
        const vl = buildLayer(view, meta, 'fromview', 1);
        await view.publishLayer(vl.workDir, vl.meta, vl.nodes);
      } finally { await view.close(); }
      expect(fs.existsSync(b.layout.catalog)).toBe(false);
      // Another process (or thread) opening the folder as an embedded store would make a second catalog: refused.
      const c = await cluster.open('two', 'c');
      await c.close();
      expect(() => Store.open(c.root)).toThrow(/belongs to a cluster host.*Store\.connect/);
      expect(fs.existsSync(c.layout.catalog)).toBe(false);
      await Promise.all([a.refresh(), b.refresh()]);
      expect(a.getLayer('shared', 'fromview')).toBeDefined();
      expect(b.getLayer('shared', 'fromview')).toBeDefined();
      // A deletion on one host: the other's refresh drops the rows and its local copy.
      await a.deleteDataset('shared');
      expect(await b.refresh()).toBe(true);
      expect(b.getDataset('shared')).toBeUndefined();
      expect(fs.existsSync(b.layout.dataset(meta.dir))).toBe(false);
    } finally {
      await a.close();
      await b.close();
    }
  }, 90_000);

  it('a failing upload publishes nothing, on either host', async () => {
    const t = await clusterTargets('upload');
    const bucket = openBlobStore(t.storage);
    const a = await cluster.open('upload', 'a', { storage: failingNodesUpload(bucket) });
    const b = await cluster.open('upload', 'b');
    try {
      const { dir, meta } = builtCopy(a, 'half', '1-aaa');
      await expect(a.publishDataset(dir, meta, srcNodes)).rejects.toThrow(/injected: upload of nodes.bin failed/);
      expect(a.getDataset('half')).toBeUndefined();
      await b.refresh();
      expect(b.getDataset('half')).toBeUndefined();
      const left: string[] = [];
      for await (const o of bucket.list(StoreKeys.dataset(meta.dir))) left.push(o.key);
      expect(left).toEqual([]);
    } finally {
      await a.close();
      await b.close();
      await bucket.close();
    }
  }, 60_000);

  it("a reader refreshing during publications never sees half of one", async () => {
    const a = await cluster.open('race', 'a');
    const b = await cluster.open('race', 'b');
    let done = false;
    let watch: Promise<void> = Promise.resolve();
    try {
      // Many node rows (several INSERT batches in the writer's transaction): the same payloads under more keys.
      const many: NodeRecord[] = [];
      for (let i = 0; i < 4_500; i++) many.push({ ...srcNodes[i % srcNodes.length], key: `r${i.toString(8)}` });
      const seen: number[] = [];
      watch = (async () => {
        while (!done) {
          await b.refresh();
          const m = b.getDataset('big');
          if (m) seen.push(b.nodes('big').length === m.nodeCount ? m.nodeCount : -b.nodes('big').length);
        }
      })();
      for (let v = 1; v <= 3; v++) {
        const { dir, meta } = builtCopy(a, 'big', `${v}-run`);
        const nodes = many.slice(0, 1_500 * v);
        await a.publishDataset(dir, { ...meta, nodeCount: nodes.length }, nodes);
      }
      done = true;
      await watch;
      await b.refresh();
      expect(b.nodes('big').length).toBe(4_500);
      expect(seen.length).toBeGreaterThan(0);
      expect(seen.filter((n) => n < 0)).toEqual([]);
      expect(new Set(seen).size).toBeLessThanOrEqual(3);
    } finally {
      done = true;
      await watch.catch(() => {});
      await a.close();
      await b.close();
    }
  }, 90_000);
});

describe('cluster mode: ingest jobs', () => {
  it('jobs go to the shared catalog with their host; connecting fails this host\'s dead ones, not others\'', async () => {
    const t = await clusterTargets('jobs');
    const s = await configs[2].open('jobs', 'a');
    const sql = await openSql(t.db, { schema: 'catalog' });
    try {
      const live = await s.beginJob('x', ['/in.las']);
      await sql.run("INSERT INTO ingest_jobs (id, dataset_id, inputs, state, started_at, host) VALUES ('999999-dead-a', 'x', '[]', 'running', 'now', ?), ('999998-dead-b', 'x', '[]', 'running', 'now', 'another-host')", [os.hostname()]);
      const s2 = await configs[2].open('jobs', 'b');
      await s2.close();
      const state = async (id: string) => (await sql.get<{ state: string }>('SELECT state FROM ingest_jobs WHERE id = ?', [id]))?.state;
      expect(await state('999999-dead-a')).toBe('failed');
      expect(await state('999998-dead-b')).toBe('running');
      expect(await state(live)).toBe('running');
      await s.finishJob(live);
      expect(await state(live)).toBe('done');
      expect(s.db.prepare('SELECT count(*) AS n FROM ingest_jobs').get()).toEqual({ n: 0 }); // not in the replica
    } finally {
      await sql.close();
      await s.close();
    }
  }, 60_000);
});

describe('catalog.sqlite files made before', () => {
  it('a catalog at schema version 2 opens, migrates on and keeps its datasets', async () => {
    const root = path.join(tmp, 'old');
    fs.cpSync(srcDir, root, { recursive: true });
    // A catalog.sqlite as the store wrote it before cluster mode: the first two migrations' text, user_version 2.
    fs.rmSync(path.join(root, 'catalog.sqlite'));
    fs.rmSync(path.join(root, 'catalog.sqlite-wal'), { force: true });
    fs.rmSync(path.join(root, 'catalog.sqlite-shm'), { force: true });
    const old = new Database(path.join(root, 'catalog.sqlite'));
    for (const m of CATALOG_MIGRATIONS.slice(0, 2)) old.exec(typeof m === 'string' ? m : m.sqlite);
    old.pragma('user_version = 2');
    old.prepare('ATTACH DATABASE ? AS src').run(src.layout.catalog);
    old.exec('INSERT INTO datasets SELECT * FROM src.datasets; INSERT INTO nodes SELECT * FROM src.nodes; INSERT INTO ingest_jobs SELECT id, dataset_id, inputs, state, started_at, finished_at, error FROM src.ingest_jobs;');
    old.exec('DETACH DATABASE src');
    old.close();
    const s = await Store.connect(root, { create: false });
    try {
      expect(s.storage).toBeNull();
      expect(s.db.pragma('user_version', { simple: true })).toBe(CATALOG_MIGRATIONS.length);
      expect(s.getDataset('simple')).toEqual(srcMeta);
      expect(s.readNodePayload('simple', srcNodes[0]).equals(srcPayload(srcNodes[0]))).toBe(true);
      expect(await s.refresh()).toBe(false);
      await s.deleteDataset('simple');
      expect(s.listDatasets()).toEqual([]);
    } finally { await s.close(); }
  });
});
