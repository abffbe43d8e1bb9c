/**
 * Deferred deletion in cluster mode (gc.ts), on a real SeaweedFS (S3) and PostgreSQL started here on free
 * loopback ports and stopped in afterAll: an unpublished version's (or layer's) objects stay readable by a
 * host that has not refreshed yet until its grace has passed and a sweep ran; two sweepers take each prefix
 * once; a failed delete is retried; a prefix the catalog still uses is never deleted; dead runs' leftovers
 * under the scratch prefixes go once a day old, fresh ones stay (the clock injected, not waited for); the
 * same on a sqlite catalog with a storage backend; the grace's settings.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, startSeaweedfs, type RunningPostgres, type SeaweedfsService } from '@vantage/cluster';
import { ingest, ingestPrefix } from '@vantage/lod';
import { openSql, type SqlDb } from '@vantage/sql';
import { BlobNotFoundError, LocalBlobStore, openBlobStore, type BlobStore } from '@vantage/storage';
import { Store, StoreKeys, type DatasetMeta, type LayerMeta, type LayerNodeRecord, type NodeRecord } from '../src/index.ts';
import { ORPHAN_AGE_MS } from '../src/gc.ts';
import { sharedData } from '../../../tests/data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-gc-'));
let src: Store;
let srcMeta: DatasetMeta;
let srcNodes: NodeRecord[];
let sw: SeaweedfsService | undefined;
let pg: RunningPostgres | undefined;
let seq = 0;

beforeAll(async () => {
  srcMeta = (await ingest(path.join(tmp, 'src'), [sharedData('laspy/simple1_4.las')], { id: 'simple', maxLeafPoints: 1_000, gridSize: 16, workers: 1 })).dataset;
  src = Store.open(path.join(tmp, 'src'), { create: false });
  srcMeta = src.getDataset('simple')!;
  srcNodes = src.nodes('simple');
  [sw, pg] = await Promise.all([startSeaweedfs({ dir: path.join(tmp, 'sw') }), startPostgres({ dir: path.join(tmp, 'pg') })]);
  Object.assign(process.env, sw.env);
}, 150_000);

afterAll(async () => {
  await src?.close();
  await Promise.all([sw?.stop(), pg?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
});

/** A fresh shared catalog and bucket prefix: what the hosts of one cluster share. */
async function cluster(): Promise<{ db: string; storage: string; sql: SqlDb; host(name: string, o?: Record<string, unknown>): Promise<Store> }> {
  const n = ++seq;
  const db = await pg!.database(`gc${n}`);
  const storage = sw!.storageUrl('gc-test', `c${n}`);
  const sql = await openSql(db, { schema: 'catalog' });
  return {
    db, storage, sql,
    // sweepEveryS 0: the test sweeps (a timer's sweep would race the assertions); cacheBytes 0: reads reach the bucket.
    host: (name, o = {}) => Store.connect(path.join(tmp, `c${n}-${name}`), { db, storage, sweepEveryS: 0, cacheBytes: 0, ...o }),
  };
}

function builtCopy(store: Store, id: string, build: string): { dir: string; meta: DatasetMeta } {
  const dir = store.makeWorkDir(`test-${id}-${build}`);
  fs.cpSync(src.layout.dataset(srcMeta.dir), dir, { recursive: true });
  return { dir, meta: { ...srcMeta, id, dir: `${id}@${build}`, createdAt: new Date().toISOString() } };
}

function buildLayer(store: Store, meta: DatasetMeta, name: string): { workDir: string; meta: LayerMeta; nodes: LayerNodeRecord[] } {
  const { version, workDir } = store.beginLayer(name);
  const body = Buffer.from(`layer ${name} ${version}`);
  fs.writeFileSync(path.join(workDir, 'layer.bin'), body);
  const nodes = [{ key: 'r', numPoints: srcNodes[0].numPoints, byteOffset: 0, byteSize: body.length }];
  return {
    workDir, nodes,
    meta: {
      datasetId: meta.id, name, version, datasetDir: meta.dir, attributes: [{ name: 'value', type: 'f32', noData: 'NaN', min: 0, max: 1 }],
      pointCount: meta.pointCount, nodeCount: 1, bytes: body.length, selection: {}, runId: 'test', createdAt: new Date().toISOString(),
    },
  };
}

async function keysUnder(b: BlobStore, prefix: string): Promise<string[]> {
  const out: string[] = [];
  for await (const o of b.list(prefix)) out.push(o.key);
  return out;
}

const rows = async (sql: SqlDb) => sql.all<{ prefix: string; due_at: number }>('SELECT prefix, due_at FROM garbage ORDER BY prefix');
const payload = (n: NodeRecord): Buffer => src.readNodePayload('simple', n);

describe('deferred deletion on SeaweedFS + PostgreSQL', () => {
  it('a replaced version stays readable by a host that has not refreshed until its grace has passed and a sweep ran', async () => {
    const c = await cluster();
    const a = await c.host('a', { gcGraceS: 30 });
    const b = await c.host('b');
    const bucket = openBlobStore(c.storage);
    try {
      expect(a.gcGraceMs).toBe(30_000);
      const v1 = builtCopy(a, 'ds', '1-aaa');
      await a.publishDataset(v1.dir, v1.meta, srcNodes);
      await b.refresh();
      expect(b.getDataset('ds')!.dir).toBe('ds@1-aaa');
      const before = Date.now();
      const v2 = builtCopy(a, 'ds', '2-bbb');
      await a.publishDataset(v2.dir, v2.meta, srcNodes);
      // The commit recorded the old version, due after the grace; its objects are all still there.
      const [row] = await rows(c.sql);
      expect(row.prefix).toBe(StoreKeys.dataset('ds@1-aaa'));
      expect(row.due_at).toBeGreaterThanOrEqual(before + 30_000);
      expect(row.due_at).toBeLessThanOrEqual(Date.now() + 30_000);
      expect(await keysUnder(bucket, StoreKeys.dataset('ds@1-aaa'))).toContain(StoreKeys.nodes('ds@1-aaa'));
      // Host b has not refreshed: it still serves version 1, from the bucket.
      expect(b.getDataset('ds')!.dir).toBe('ds@1-aaa');
      for (const n of srcNodes) expect((await b.readNodePayloadAsync('ds', n)).equals(payload(n))).toBe(true);
      // A sweep before the due time deletes nothing.
      expect(await a.sweep()).toEqual({ deleted: [], kept: [], failed: [], orphans: 0 });
      expect(await rows(c.sql)).toHaveLength(1);
      // After the grace (the clock moved, not waited for): the objects go, then the row.
      const r = await b.sweep({ now: Date.now() + 31_000, orphans: false });
      expect(r).toEqual({ deleted: [StoreKeys.dataset('ds@1-aaa')], kept: [], failed: [], orphans: 0 });
      expect(await keysUnder(bucket, StoreKeys.dataset('ds@1-aaa'))).toEqual([]);
      expect(await rows(c.sql)).toEqual([]);
      await expect(b.readNodePayloadAsync('ds', srcNodes[0])).rejects.toBeInstanceOf(BlobNotFoundError);
      // The current version is untouched; b catches up and reads it.
      await b.refresh();
      for (const n of srcNodes.slice(0, 3)) expect((await b.readNodePayloadAsync('ds', n)).equals(payload(n))).toBe(true);
      expect(await keysUnder(bucket, StoreKeys.dataset('ds@2-bbb'))).toContain(StoreKeys.nodes('ds@2-bbb'));
    } finally {
      await Promise.all([a.close(), b.close(), bucket.close(), c.sql.close()]);
    }
  }, 60_000);

  it('a replaced or deleted layer and a deleted dataset wait for their grace the same way', async () => {
    const c = await cluster();
    const a = await c.host('a', { gcGraceS: 1 });
    const b = await c.host('b');
    const bucket = openBlobStore(c.storage);
    try {
      const v = builtCopy(a, 'lay', '1-aaa');
      await a.publishDataset(v.dir, v.meta, srcNodes);
      const l1 = buildLayer(a, v.meta, 'alpha');
      await a.publishLayer(l1.workDir, l1.meta, l1.nodes);
      await b.refresh();
      const l2 = buildLayer(a, v.meta, 'alpha');
      await a.publishLayer(l2.workDir, l2.meta, l2.nodes);
      expect((await rows(c.sql)).map((x) => x.prefix)).toEqual([StoreKeys.layer(v.meta.dir, 'alpha', l1.meta.version)]);
      // b, not refreshed, still reads the replaced layer.
      expect((await b.readLayerPayloadAsync(b.getLayer('lay', 'alpha')!, l1.nodes[0])).toString()).toBe(`layer alpha ${l1.meta.version}`);
      expect(await a.deleteLayer('lay', 'alpha')).toBe(true);
      await a.deleteDataset('lay');
      const unpublished = [StoreKeys.dataset(v.meta.dir), StoreKeys.layer(v.meta.dir, 'alpha', l1.meta.version), StoreKeys.layer(v.meta.dir, 'alpha', l2.meta.version)].sort();
      expect((await rows(c.sql)).map((x) => x.prefix).sort()).toEqual(unpublished);
      for (const n of srcNodes.slice(0, 3)) expect((await b.readNodePayloadAsync('lay', n)).equals(payload(n))).toBe(true);
      // A real wait past the 1 s grace, then a sweep: everything of the version is gone.
      await new Promise((r) => setTimeout(r, 1_100));
      const r = await b.sweep({ orphans: false });
      expect(r.deleted.sort()).toEqual(unpublished);
      expect(await keysUnder(bucket, StoreKeys.dataset(v.meta.dir))).toEqual([]);
      expect(await rows(c.sql)).toEqual([]);
    } finally {
      await Promise.all([a.close(), b.close(), bucket.close(), c.sql.close()]);
    }
  }, 60_000);

  it('two hosts sweeping at once delete each prefix once, without errors', async () => {
    const c = await cluster();
    const calls = new Map<string, number>();
    const counting = (inner: BlobStore): BlobStore => new Proxy(inner, {
      get(target, prop, recv) {
        if (prop === 'deletePrefix') return async (p: string) => { calls.set(p, (calls.get(p) ?? 0) + 1); return target.deletePrefix(p); };
        const v = Reflect.get(target, prop, recv);
        return typeof v === 'function' ? v.bind(target) : v;
      },
    });
    const ba = openBlobStore(c.storage);
    const bb = openBlobStore(c.storage);
    const a = await c.host('a', { storage: counting(ba) });
    const b = await c.host('b', { storage: counting(bb) });
    try {
      const prefixes = Array.from({ length: 150 }, (_, i) => StoreKeys.dataset(`junk@${i}-x`));
      for (const p of prefixes.slice(0, 20)) await ba.put(`${p}nodes.bin`, Buffer.from(p));
      const past = Date.now() - 1000;
      for (const p of prefixes) await c.sql.run('INSERT INTO garbage (prefix, due_at) VALUES (?, ?)', [p, past]);
      const [ra, rb] = await Promise.all([a.sweep({ orphans: false }), b.sweep({ orphans: false })]);
      expect([...ra.failed, ...rb.failed, ...ra.kept, ...rb.kept]).toEqual([]);
      expect([...ra.deleted, ...rb.deleted].sort()).toEqual([...prefixes].sort());
      expect(ra.deleted.filter((p) => rb.deleted.includes(p))).toEqual([]);
      expect([...calls.values()].every((n) => n === 1)).toBe(true);
      expect(calls.size).toBe(prefixes.length);
      expect(await keysUnder(ba, 'datasets/')).toEqual([]);
      expect(await rows(c.sql)).toEqual([]);
    } finally {
      await Promise.all([a.close(), b.close(), c.sql.close()]);
      await Promise.all([ba.close(), bb.close()]);
    }
  }, 60_000);

  it('a failed delete stays for the next sweep; a prefix the catalog still uses is never deleted', async () => {
    const c = await cluster();
    let fail = true;
    const inner = openBlobStore(c.storage);
    const flaky = new Proxy(inner, {
      get(target, prop, recv) {
        if (prop === 'deletePrefix') return async (p: string) => { if (fail) throw new Error('injected: DeleteObjects refused'); return target.deletePrefix(p); };
        const v = Reflect.get(target, prop, recv);
        return typeof v === 'function' ? v.bind(target) : v;
      },
    });
    const a = await c.host('a', { storage: flaky, gcGraceS: 5 });
    try {
      const v1 = builtCopy(a, 'f', '1-aaa');
      await a.publishDataset(v1.dir, v1.meta, srcNodes);
      const v2 = builtCopy(a, 'f', '2-bbb');
      await a.publishDataset(v2.dir, v2.meta, srcNodes);
      const later = Date.now() + 6_000;
      expect(await a.sweep({ now: later, orphans: false })).toEqual({ deleted: [], kept: [], failed: [StoreKeys.dataset('f@1-aaa')], orphans: 0 });
      expect(await keysUnder(inner, StoreKeys.dataset('f@1-aaa'))).not.toEqual([]);
      expect((await rows(c.sql)).map((x) => x.prefix)).toEqual([StoreKeys.dataset('f@1-aaa')]);
      fail = false;
      expect((await a.sweep({ now: later + 1, orphans: false })).deleted).toEqual([StoreKeys.dataset('f@1-aaa')]);
      expect(await keysUnder(inner, StoreKeys.dataset('f@1-aaa'))).toEqual([]);
      // A row naming the current version (or one of its files, or the current layer) is dropped, its objects kept.
      const l = buildLayer(a, v2.meta, 'beta');
      await a.publishLayer(l.workDir, l.meta, l.nodes);
      const live = [StoreKeys.dataset('f@2-bbb'), StoreKeys.nodes('f@2-bbb'), StoreKeys.layer('f@2-bbb', 'beta', l.meta.version), 'datasets/', 'tmp/x/'];
      for (const p of live) await c.sql.run('INSERT INTO garbage (prefix, due_at) VALUES (?, ?)', [p, 0]);
      const r = await a.sweep({ orphans: false });
      expect(r.deleted).toEqual([]);
      expect(r.kept.sort()).toEqual([...live].sort());
      expect(await rows(c.sql)).toEqual([]);
      expect(await keysUnder(inner, StoreKeys.dataset('f@2-bbb'))).toContain(StoreKeys.nodes('f@2-bbb'));
      expect(await keysUnder(inner, StoreKeys.layer('f@2-bbb', 'beta', l.meta.version))).toHaveLength(1);
      for (const n of srcNodes.slice(0, 3)) expect((await a.readNodePayloadAsync('f', n)).equals(payload(n))).toBe(true);
    } finally {
      await a.close();
      await Promise.all([inner.close(), c.sql.close()]);
    }
  }, 60_000);

  it('objects a dead run left under tmp/ and work/ go once a day old; fresh ones and published ones stay', async () => {
    const c = await cluster();
    const a = await c.host('a');
    const bucket = openBlobStore(c.storage);
    try {
      const v = builtCopy(a, 'keep', '1-aaa');
      await a.publishDataset(v.dir, v.meta, srcNodes);
      const dead = [`${ingestPrefix('gone@1-dead')}/input/0/x.las`, `${ingestPrefix('gone@1-dead')}/cells/r0.bin`, 'work/pipeline/session-1/t1.in'];
      for (const k of dead) await bucket.put(k, Buffer.from(k));
      // S3's LastModified has whole seconds: the fresh one is written in a later second.
      await new Promise((r) => setTimeout(r, 1_200));
      const fresh = `${ingestPrefix('live@2-run')}/input/0/y.las`;
      await bucket.put(fresh, Buffer.from('fresh'));
      const listed = new Map<string, number>();
      for await (const o of bucket.list('')) listed.set(o.key, o.modified!);
      expect(listed.get(fresh)! - listed.get(dead[0])!).toBeGreaterThanOrEqual(1_000);
      // Today nothing is a day old.
      expect((await a.sweep()).orphans).toBe(0);
      expect(await keysUnder(bucket, 'tmp/')).toHaveLength(3);
      // A day after the fresh object minus half a second: the others are over a day old, it is not.
      const r = await a.sweep({ now: listed.get(fresh)! + ORPHAN_AGE_MS - 500 });
      expect(r.orphans).toBe(3);
      expect(await keysUnder(bucket, 'tmp/')).toEqual([fresh]);
      expect(await keysUnder(bucket, 'work/')).toEqual([]);
      // Published objects are never orphans, however old.
      expect(await keysUnder(bucket, StoreKeys.dataset(v.meta.dir))).toContain(StoreKeys.nodes(v.meta.dir));
      const r2 = await a.sweep({ now: Date.now() + 10 * ORPHAN_AGE_MS });
      expect(r2.orphans).toBe(1);
      expect(await keysUnder(bucket, StoreKeys.dataset(v.meta.dir))).toContain(StoreKeys.nodes(v.meta.dir));
    } finally {
      await Promise.all([a.close(), bucket.close(), c.sql.close()]);
    }
  }, 60_000);

  it('a connected store sweeps by itself every sweepEveryS, and stops when closed', async () => {
    const c = await cluster();
    const a = await c.host('a', { gcGraceS: 0.5, sweepEveryS: 0.3 });
    const bucket = openBlobStore(c.storage);
    let open = true;
    try {
      const v1 = builtCopy(a, 't', '1-aaa');
      await a.publishDataset(v1.dir, v1.meta, srcNodes);
      const v2 = builtCopy(a, 't', '2-bbb');
      await a.publishDataset(v2.dir, v2.meta, srcNodes);
      expect(await keysUnder(bucket, StoreKeys.dataset('t@1-aaa'))).not.toEqual([]);
      const t0 = Date.now();
      while ((await rows(c.sql)).length && Date.now() - t0 < 10_000) await new Promise((r) => setTimeout(r, 100));
      expect(await rows(c.sql)).toEqual([]);
      expect(await keysUnder(bucket, StoreKeys.dataset('t@1-aaa'))).toEqual([]);
      // Closed: a version unpublished by another host is not swept by this one any more.
      await a.close();
      open = false;
      const b = await c.host('b', { gcGraceS: 0.2 });
      const v3 = builtCopy(b, 't', '3-ccc');
      await b.publishDataset(v3.dir, v3.meta, srcNodes);
      await b.close();
      await new Promise((r) => setTimeout(r, 1_000));
      expect((await rows(c.sql)).map((x) => x.prefix)).toEqual([StoreKeys.dataset('t@2-bbb')]);
    } finally {
      if (open) await a.close();
      await Promise.all([bucket.close(), c.sql.close()]);
    }
  }, 60_000);
});

describe('deferred deletion on a sqlite catalog with a storage folder', () => {
  it('records the old version in catalog.sqlite and sweeps it once due', async () => {
    const folder = path.join(tmp, 'mix-storage');
    const s = await Store.connect(path.join(tmp, 'mix-host'), { storage: folder, gcGraceS: 60, sweepEveryS: 0 });
    const reader = await Store.connect(path.join(tmp, 'mix-reader'), { storage: folder, db: path.join(tmp, 'mix-host', 'catalog.sqlite'), sweepEveryS: 0 });
    const files = new LocalBlobStore(folder);
    try {
      const v1 = builtCopy(s, 'm', '1-aaa');
      await s.publishDataset(v1.dir, v1.meta, srcNodes);
      const v2 = builtCopy(s, 'm', '2-bbb');
      await s.publishDataset(v2.dir, v2.meta, srcNodes);
      expect(s.db.prepare('SELECT prefix FROM garbage').all()).toEqual([{ prefix: StoreKeys.dataset('m@1-aaa') }]);
      expect((await reader.readNodePayloadAsync(v1.meta, srcNodes[0])).equals(payload(srcNodes[0]))).toBe(true);
      expect((await reader.sweep({ orphans: false })).deleted).toEqual([]);
      expect((await reader.sweep({ now: Date.now() + 61_000, orphans: false })).deleted).toEqual([StoreKeys.dataset('m@1-aaa')]);
      expect(await keysUnder(files, StoreKeys.dataset('m@1-aaa'))).toEqual([]);
      expect(s.db.prepare('SELECT count(*) AS n FROM garbage').get()).toEqual({ n: 0 });
      expect(await keysUnder(files, StoreKeys.dataset('m@2-bbb'))).toContain(StoreKeys.nodes('m@2-bbb'));
      // A stale scratch file (its mtime a day and a minute back) goes; published files do not.
      await files.put('tmp/ingest/x@1-dead/part.bin', Buffer.from('x'));
      const old = (Date.now() - ORPHAN_AGE_MS - 60_000) / 1000;
      fs.utimesSync(files.file('tmp/ingest/x@1-dead/part.bin'), old, old);
      await files.put('tmp/ingest/y@2-live/part.bin', Buffer.from('y'));
      expect((await s.sweep()).orphans).toBe(1);
      expect(await keysUnder(files, 'tmp/')).toEqual(['tmp/ingest/y@2-live/part.bin']);
    } finally {
      await Promise.all([s.close(), reader.close(), files.close()]);
    }
  }, 60_000);
});

describe('the grace setting', () => {
  it('VANTAGE_GC_GRACE_S sets the default; 0 deletes at the commit and records nothing; a bad value is an error naming it', async () => {
    const c = await cluster();
    const bucket = openBlobStore(c.storage);
    const saved = process.env.VANTAGE_GC_GRACE_S;
    try {
      process.env.VANTAGE_GC_GRACE_S = '90';
      const d = await c.host('env');
      expect(d.gcGraceMs).toBe(90_000);
      await d.close();
      delete process.env.VANTAGE_GC_GRACE_S;
      const e = await c.host('default');
      expect(e.gcGraceMs).toBe(600_000);
      await e.close();
      process.env.VANTAGE_GC_GRACE_S = 'ten';
      await expect(c.host('bad')).rejects.toThrow(/VANTAGE_GC_GRACE_S: must be a number of seconds ≥ 0.*"ten"/);
      await expect(c.host('bad2', { gcGraceS: -1 })).rejects.toThrow(/gcGraceS: must be a number of seconds/);
      // The embedded default ignores it (no storage: files go at the commit, as always).
      const emb = await Store.connect(path.join(tmp, 'emb'), {});
      expect(emb.gcGraceMs).toBe(0);
      await emb.close();
      process.env.VANTAGE_GC_GRACE_S = '0';
      const z = await c.host('zero');
      try {
        const v1 = builtCopy(z, 'z', '1-aaa');
        await z.publishDataset(v1.dir, v1.meta, srcNodes);
        const v2 = builtCopy(z, 'z', '2-bbb');
        await z.publishDataset(v2.dir, v2.meta, srcNodes);
        expect(await keysUnder(bucket, StoreKeys.dataset('z@1-aaa'))).toEqual([]);
        expect(await rows(c.sql)).toEqual([]);
      } finally { await z.close(); }
    } finally {
      if (saved === undefined) delete process.env.VANTAGE_GC_GRACE_S;
      else process.env.VANTAGE_GC_GRACE_S = saved;
      await Promise.all([bucket.close(), c.sql.close()]);
    }
  }, 60_000);
});
