/**
 * tus uploads in cluster mode, on a real SeaweedFS and PostgreSQL: the servers (openServer, as `vantage serve
 * --storage --db` runs it, each with its own local folder) keep the uploads' bytes in the shared bucket
 * (@tus/s3-store under StoreKeys.upload), so an upload made through A is resumed through B (HEAD, PATCH), finished,
 * verified (sha256), ingested and published by whichever replica took its last byte, with the nodes of an ingest
 * of the same file. Quota, size limit, cancel and expiry work from any replica, and an upload's end removes its
 * objects (the file, .info, .part, the multipart upload's parts). Two PATCHes of one upload at once on two replicas:
 * the tus lock is a lease in the row, one writes and the other gets 409. A `vantage serve` process killed right
 * after it received an upload's last byte leaves it to another replica (one only: the take-over is a conditional
 * update; another host's upload only once its heartbeat is stale), also through a replica's own timer; complete
 * bytes whose server died before taking them are taken; leftovers of ended uploads are swept. A storage that stops
 * answering mid-PATCH gives a 503 JSON error naming the upload, and the upload resumes once it is back.
 */
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { Readable } from 'node:stream';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startPostgres, startSeaweedfs, startServer, type RunningPostgres, type RunningService, type SeaweedfsService } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { createServer, openServer, type RunningServer, type VantageServer } from '@vantage/server';
import { openBlobStore, type BlobStore } from '@vantage/storage';
import { StoreKeys } from '@vantage/store';
import { sharedData } from './data.ts';
import { writeSceneLas } from './scene-file.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-uploads-'));
const REAL = sharedData('pdal/autzen_trim.laz');
const sceneFile = path.join(tmp, 'scene.las');
const QUOTA = 40 * 2 ** 20;
const MAX = 30 * 2 ** 20;
/** The ingest settings of every side (the same settings, the same nodes). */
const INGEST = { workers: 2 };
let sw: SeaweedfsService | undefined;
let pg: RunningPostgres | undefined;
let storage = '', db = '';
let bucket: BlobStore;
let proxy: CuttableProxy;
let killable: RunningService | undefined;
interface Replica { vs: VantageServer; srv: RunningServer; name: string }
const replicas: Replica[] = [];
const A = () => replicas[0], B = () => replicas[1];
let auth: Record<string, string> = {};
const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

/** A TCP proxy to SeaweedFS's S3 port that the test can cut (connections reset, new ones refused) and restore. */
interface CuttableProxy { port: number; cut(): Promise<void>; restore(): Promise<void>; close(): Promise<void> }
async function cuttableProxy(target: number): Promise<CuttableProxy> {
  const sockets = new Set<net.Socket>();
  let server: net.Server;
  let port = 0;
  const listen = () => new Promise<void>((resolve, reject) => {
    server = net.createServer((c) => {
      const up = net.connect(target, '127.0.0.1');
      for (const s of [c, up]) { sockets.add(s); s.on('close', () => sockets.delete(s)); s.on('error', () => { c.destroy(); up.destroy(); }); }
      c.pipe(up).pipe(c);
    });
    server.once('error', reject);
    server.listen(port, '127.0.0.1', () => { port = (server.address() as net.AddressInfo).port; resolve(); });
  });
  const cut = async () => {
    await new Promise<void>((r) => { server.close(() => r()); for (const s of sockets) s.destroy(); });
  };
  await listen();
  return { port, cut, restore: listen, close: cut };
}

interface Res { status: number; headers: http.IncomingHttpHeaders; body: any; text: string }
/** One request to a replica (`base` a URL), body sent whole or in the pieces `parts` (with `between` run after the first). */
function request(base: string, method: string, p: string, o: { headers?: Record<string, string>; raw?: Buffer; parts?: Buffer[]; between?: () => Promise<void> } = {}): Promise<Res> {
  const u = new URL(p, base);
  const parts = o.parts ?? (o.raw ? [o.raw] : []);
  const length = parts.reduce((n, b) => n + b.length, 0);
  return new Promise((resolve, reject) => {
    const req = http.request({ host: u.hostname, port: u.port, path: u.pathname + u.search, method, agent: false, headers: { ...auth, ...o.headers, ...(parts.length ? { 'content-length': String(length) } : {}) } }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const text = Buffer.concat(chunks).toString('utf8');
        let body: any = null;
        try { body = JSON.parse(text); } catch { body = text; }
        resolve({ status: res.statusCode!, headers: res.headers, body, text });
      });
    });
    req.on('error', reject);
    void (async () => {
      for (let i = 0; i < parts.length; i++) {
        req.write(parts[i]);
        if (i === 0 && o.between) await o.between();
      }
      req.end();
    })();
  });
}
const TUS = { 'tus-resumable': '1.0.0' };
const b64 = (s: string) => Buffer.from(s).toString('base64');
const url = (r: Replica | RunningService) => ('srv' in r ? r.srv.url : r.url);
async function create(r: Replica | RunningService, size: number, md: Record<string, string>): Promise<Res & { id?: string }> {
  const res = await request(url(r), 'POST', '/api/uploads', { headers: { ...TUS, 'upload-length': String(size), 'upload-metadata': Object.entries(md).map(([k, v]) => `${k} ${b64(v)}`).join(',') } });
  return { ...res, id: res.headers.location ? String(res.headers.location).split('/').pop() : undefined };
}
const patch = (r: Replica | RunningService, id: string, offset: number, bytes: Buffer, o: { parts?: Buffer[]; between?: () => Promise<void> } = {}) =>
  request(url(r), 'PATCH', `/api/uploads/${id}`, { headers: { ...TUS, 'upload-offset': String(offset), 'content-type': 'application/offset+octet-stream' }, ...(o.parts ? { parts: o.parts, between: o.between } : { raw: bytes }) });
const head = (r: Replica | RunningService, id: string) => request(url(r), 'HEAD', `/api/uploads/${id}`, { headers: TUS });

/** The upload's status once it has ended (any replica answers: the row is shared). */
async function settled(r: Replica, id: string, ms = 60_000): Promise<any> {
  const t0 = Date.now();
  for (;;) {
    const s = await request(url(r), 'GET', `/api/uploads/${id}`);
    expect(s.status, s.text).toBe(200);
    if (['published', 'failed', 'cancelled'].includes(s.body.status)) return s.body;
    if (Date.now() - t0 > ms) throw new Error(`upload ${id} still ${s.body.status} after ${ms} ms`);
    await sleep(200);
  }
}
/** Every object and open multipart upload of an upload left in the bucket. */
async function leftOf(id: string): Promise<string[]> {
  const out: string[] = [];
  for await (const o of bucket.list(StoreKeys.upload(id))) out.push(o.key);
  const store = await A().vs.uploads.uploads.shared!.datastore();
  out.push(...(await store.openUploads(A().vs.uploads.uploads.shared!.keyOf(id))).map((k) => `multipart ${k}`));
  return out;
}
async function until<T>(what: string, f: () => Promise<T | null | undefined | false>, ms = 15_000): Promise<T> {
  const t0 = Date.now();
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() - t0 > ms) throw new Error(`not within ${ms} ms: ${what}`);
    await sleep(100);
  }
}

beforeAll(async () => {
  [sw, pg] = await Promise.all([startSeaweedfs({ dir: path.join(tmp, 'seaweedfs') }), startPostgres({ dir: path.join(tmp, 'pg') })]);
  Object.assign(process.env, sw.env);
  storage = sw.storageUrl('uploads-test', 'cluster');
  db = await pg.database('vantage');
  bucket = openBlobStore(storage);
  // A scene of ~11 MB: more than one 8 MiB part of a multipart upload.
  await writeSceneLas(sceneFile, { points: 320_000, seed: 5 });
  // B reaches the storage through a proxy the last test cuts.
  proxy = await cuttableProxy(Number(new URL(sw.endpoint).port));
  const viaProxy = storage.replace(sw.endpoint, `http://127.0.0.1:${proxy.port}`);
  expect(viaProxy).not.toBe(storage);
  for (const [name, st] of [['a', storage], ['b', viaProxy]] as const) {
    const vs = await openServer({ storeDir: path.join(tmp, name), storage: st, db, webRoot: path.join(tmp, 'no-web'), quotaBytes: QUOTA, maxUploadBytes: MAX, ingestWorkers: INGEST.workers, pipelineThreads: 1,
      // Take-overs when this test calls recover(), not on a timer in the middle of its steps.
      uploadsTiming: { takeOverEveryMs: 0 } });
    replicas.push({ vs, srv: await vs.listen(0, '127.0.0.1'), name });
  }
  const ann = await A().vs.access.users.create({ username: 'ann', password: 'ann cluster uploads password 9', role: 'user' });
  auth = { authorization: `Bearer ${(await A().vs.access.users.createToken(ann.id, 'cluster uploads')).token}` };
}, 150_000);

afterAll(async () => {
  await killable?.stop().catch(() => undefined);
  for (const r of replicas) await r.srv.close({ graceMs: 100 }).catch(() => undefined);
  await proxy?.close().catch(() => undefined);
  await bucket?.close().catch(() => undefined);
  await Promise.all([sw?.stop(), pg?.stop()]);
  fs.rmSync(tmp, { recursive: true, force: true });
}, 60_000);

describe('tus uploads across replicas (bytes in the shared object storage)', () => {
  it('made and partly sent through A, resumed through B: verified, ingested, published; both replicas serve the nodes of an ingest of the file', async () => {
    const data = fs.readFileSync(sceneFile);
    expect(data.length).toBeGreaterThan(9 * 2 ** 20);
    const sha256 = createHash('sha256').update(data).digest('hex');
    const c = await create(A(), data.length, { filename: 'scene.las', sha256 });
    expect(c.status, c.text).toBe(201);
    const id = c.id!;
    expect(c.headers.location).toBe(`/api/uploads/${id}`);
    // 9 MiB on A: one 8 MiB part and 1 MiB short of a part (the .part object).
    const first = 9 * 2 ** 20;
    const p1 = await patch(A(), id, 0, data.subarray(0, first));
    expect(p1.status, p1.text).toBe(204);
    expect(p1.headers['upload-offset']).toBe(String(first));
    expect((await leftOf(id)).sort()).toEqual([StoreKeys.upload(id) + '.info', StoreKeys.upload(id) + '.part', `multipart ${A().vs.uploads.uploads.shared!.keyOf(id)}`].sort());
    // B never saw a byte of it: its offset is what the storage holds, and so is its status.
    const h = await head(B(), id);
    expect(h.status).toBe(200);
    expect([h.headers['upload-offset'], h.headers['upload-length']]).toEqual([String(first), String(data.length)]);
    expect((await request(url(B()), 'GET', `/api/uploads/${id}`)).body).toMatchObject({ status: 'uploading', offset: first, size: data.length });
    // A wrong offset is refused by B as by A (409, nothing written).
    expect((await patch(B(), id, 100, data.subarray(100, 200))).status).toBe(409);
    const p2 = await patch(B(), id, first, data.subarray(first));
    expect(p2.status, p2.text).toBe(204);
    expect(p2.headers['upload-offset']).toBe(String(data.length));
    const done = await settled(B(), id);
    expect(done, JSON.stringify(done)).toMatchObject({ status: 'published', dataset: 'scene', pointsTotal: 320_000 });
    // The replica that took the last byte ingested it (its copy under its tmp/ is gone), nothing is left in the bucket.
    const row = (await B().vs.uploads.uploads.db.get(id))!;
    expect([row.worker, row.host]).toEqual([process.pid, os.hostname()]);
    await until('the upload\'s objects are removed', async () => (await leftOf(id)).length === 0);
    expect(fs.readdirSync(path.join(tmp, 'b', 'tmp')).filter((n) => n.includes(id))).toEqual([]);
    // Done: HEAD on either replica says every byte arrived.
    for (const r of replicas) expect((await head(r, id)).headers['upload-offset']).toBe(String(data.length));

    // The same file ingested by the library into a plain store, served by the embedded server.
    const refDir = path.join(tmp, 'reference');
    await ingest(refDir, [sceneFile], { id: 'scene', ...INGEST });
    const ref = createServer({ storeDir: refDir, webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1 });
    const refSrv = await ref.listen(0, '127.0.0.1');
    try {
      await ref.access.datasets.set('scene', { public: true });
      const hierarchy = async (base: string) => {
        const r = await request(base, 'GET', '/api/datasets/scene/hierarchy?depth=4');
        expect(r.status, `${base}: ${r.text}`).toBe(200);
        return r.body as { version: string; nodes: { key: string }[] };
      };
      const hr = await hierarchy(refSrv.url);
      for (const r of replicas) {
        await until(`${r.name} lists scene`, async () => (await request(url(r), 'GET', '/api/datasets')).body.datasets?.some((d: any) => d.id === 'scene'));
        const hc = await hierarchy(url(r));
        expect(hc.nodes.map((n) => n.key)).toEqual(hr.nodes.map((n) => n.key));
        for (const n of hr.nodes.slice(0, 6)) {
          const [x, y] = await Promise.all([
            request(url(r), 'GET', `/api/datasets/scene/v/${hc.version}/nodes/${n.key}`, { headers: { 'accept-encoding': 'br' } }),
            request(refSrv.url, 'GET', `/api/datasets/scene/v/${hr.version}/nodes/${n.key}`, { headers: { 'accept-encoding': 'br' } }),
          ]);
          expect([x.status, y.status]).toEqual([200, 200]);
          expect(x.text.length).toBeGreaterThan(0);
          expect(x.text === y.text, `${r.name}: node ${n.key} differs from the reference ingest`).toBe(true);
        }
      }
    } finally {
      await refSrv.close({ graceMs: 100 });
    }
  }, 120_000);

  it('two PATCHes of one upload at once through A and B: the lock is the row\'s, so one writes and the other is refused', async () => {
    const data = fs.readFileSync(REAL);
    const c = await create(A(), data.length, { filename: 'raced.laz', sha256: createHash('sha256').update(data).digest('hex') });
    const id = c.id!;
    const half = 300_000;
    const [x, y] = await Promise.all([patch(A(), id, 0, data.subarray(0, half)), patch(B(), id, 0, data.subarray(0, half))]);
    expect([x.status, y.status].sort(), `${x.text} ${y.text}`).toEqual([204, 409]);
    for (const r of replicas) expect((await head(r, id)).headers['upload-offset']).toBe(String(half));
    expect((await patch(B(), id, half, data.subarray(half))).status).toBe(204);
    expect(await settled(A(), id)).toMatchObject({ status: 'published', dataset: 'raced' });
    // The lock was given back (a lease in the row).
    const row = await A().vs.uploads.uploads.db.sql.get<{ lock_owner: string | null }>('SELECT lock_owner FROM uploads WHERE id = ?', [id]);
    expect(row?.lock_owner).toBeNull();
  }, 60_000);

  it('size limit, quota, cancel and expiry from any replica; an upload\'s end removes its objects', async () => {
    expect((await create(A(), MAX + 1, { filename: 'big.laz' })).status).toBe(413);
    const a = await create(A(), 25 * 2 ** 20, { filename: 'part.laz' });
    expect(a.status, a.text).toBe(201);
    // The quota counts the shared table: B refuses the second 25 MiB while A's is unfinished.
    const over = await create(B(), 25 * 2 ** 20, { filename: 'part2.laz' });
    expect(over.status).toBe(413);
    expect(over.body.error).toMatchObject({ code: 'payload_too_large', quotaBytes: QUOTA });
    expect((await patch(A(), a.id!, 0, Buffer.alloc(6 * 2 ** 20, 7))).status).toBe(204);
    expect((await leftOf(a.id!)).length).toBeGreaterThan(0);
    // Cancelled through B: the objects (and the multipart upload's part) are gone, the quota is free again.
    const del = await request(url(B()), 'DELETE', `/api/uploads/${a.id}`);
    expect(del.status, del.text).toBe(200);
    expect(del.body).toMatchObject({ status: 'cancelled', error: { code: 'cancelled' } });
    await until('the cancelled upload\'s objects are removed', async () => (await leftOf(a.id!)).length === 0);
    expect((await head(A(), a.id!)).status).toBe(404);
    expect((await patch(A(), a.id!, 6 * 2 ** 20, Buffer.alloc(10))).status).toBe(409);
    // Expiry needs no bytes on a disk: B gives up the upload A received bytes of, by the row's last PATCH.
    const e = await create(B(), 25 * 2 ** 20, { filename: 'abandoned.laz' });
    expect(e.status, e.text).toBe(201);
    expect((await patch(A(), e.id!, 0, Buffer.alloc(300_000, 1))).status).toBe(204);
    expect(await B().vs.uploads.uploads.expire(Date.now() + 6 * 86_400_000)).toEqual([]);
    expect(await B().vs.uploads.uploads.expire(Date.now() + 8 * 86_400_000)).toEqual([e.id]);
    // Given up once: A's own sweep finds nothing more to do.
    expect(await A().vs.uploads.uploads.expire(Date.now() + 8 * 86_400_000)).toEqual([]);
    expect((await request(url(A()), 'GET', `/api/uploads/${e.id}`)).body).toMatchObject({ status: 'cancelled', error: { code: 'expired' } });
    expect(await leftOf(e.id!)).toEqual([]);
  }, 60_000);

  it('a server killed after an upload\'s last byte leaves it to another replica (one only); another host\'s only once stale', async () => {
    killable = await startServer({ dir: path.join(tmp, 'killable'), name: 'killable', env: { ...sw!.env, VANTAGE_STORAGE: storage, VANTAGE_DB: db } });
    const data = fs.readFileSync(REAL);
    const c = await create(B(), data.length, { filename: 'autzen.laz', sha256: createHash('sha256').update(data).digest('hex') });
    const id = c.id!;
    expect((await patch(B(), id, 0, data.subarray(0, 100_000))).status).toBe(204);
    // The last byte through the `vantage serve` process, killed the moment it answers: it had taken the upload.
    const last = await patch(killable, id, 100_000, data.subarray(100_000));
    expect(last.status, last.text).toBe(204);
    process.kill(killable.pid, 'SIGKILL');
    const udb = B().vs.uploads.uploads.db;
    const row = (await udb.get(id))!;
    expect(row.worker).toBe(killable.pid);
    expect(row.status).not.toBe('published');
    await until('the killed server has exited', async () => { try { process.kill(killable!.pid, 0); return false; } catch { return true; } });

    // Another host's server (as the row says) that is alive, as far as its heartbeat tells: left alone.
    const sql = udb.sql;
    await sql.run('UPDATE uploads SET host = ?, worker = ?, updated = ? WHERE id = ?', ['another-host', 4242, new Date().toISOString(), id]);
    expect((await B().vs.uploads.uploads.recover()).resumed).not.toContain(id);
    // Its heartbeat stale: taken over, by exactly one of two replicas trying at once.
    await sql.run('UPDATE uploads SET updated = ? WHERE id = ?', [new Date(Date.now() - 5 * 60_000).toISOString(), id]);
    const [ra, rb] = await Promise.all([A().vs.uploads.uploads.recover(), B().vs.uploads.uploads.recover()]);
    expect([ra.resumed.includes(id), rb.resumed.includes(id)].filter(Boolean)).toHaveLength(1);
    const done = await settled(A(), id);
    expect(done, JSON.stringify(done)).toMatchObject({ status: 'published', dataset: 'autzen', pointsTotal: 110_000 });
    const after = (await udb.get(id))!;
    expect([after.worker, after.host, after.attempts]).toEqual([process.pid, os.hostname(), 1]);
    await until('the upload\'s objects are removed', async () => (await leftOf(id)).length === 0);
    for (const r of replicas) await until(`${r.name} serves autzen`, async () => (await request(url(r), 'GET', '/api/datasets/autzen')).status === 200);
  }, 120_000);

  it('bytes complete but never taken (the receiving server died first) are taken at the next sweep; leftovers of ended uploads are swept', async () => {
    const data = fs.readFileSync(REAL);
    const u = B().vs.uploads.uploads;
    const c = await create(A(), data.length, { filename: 'untaken.laz' });
    const id = c.id!;
    // Every byte written to the storage without tus's hooks: the row still says 'uploading'.
    const store = await u.shared!.datastore();
    expect(await store.write(Readable.from([data]), u.shared!.keyOf(id), 0)).toBe(data.length);
    expect((await u.db.get(id))!.status).toBe('uploading');
    // Recent: it may still be its server's, finishing the request.
    expect((await u.recover()).resumed).not.toContain(id);
    await u.db.sql.run('UPDATE uploads SET updated = ? WHERE id = ?', [new Date(Date.now() - 5 * 60_000).toISOString(), id]);
    expect((await u.recover()).resumed).toEqual([id]);
    expect(await settled(A(), id)).toMatchObject({ status: 'published', dataset: 'untaken', pointsTotal: 110_000 });

    // An upload that ended with its objects left (its removal failed) is swept once they are an hour old; an
    // unfinished one's objects are kept.
    const left = await create(A(), data.length, { filename: 'left.laz' });
    const live = await create(A(), data.length, { filename: 'live.laz' });
    for (const x of [left, live]) expect((await patch(A(), x.id!, 0, data.subarray(0, 1000))).status).toBe(204);
    await u.db.update(left.id!, { status: 'failed', errorCode: 'interrupted', errorMessage: 'test' });
    expect(await u.sweepLeftovers()).toEqual([]);
    expect(await u.sweepLeftovers(Date.now() + 2 * 3600_000)).toEqual([left.id]);
    expect(await leftOf(left.id!)).toEqual([]);
    expect((await leftOf(live.id!)).length).toBeGreaterThan(0);
    expect((await request(url(A()), 'DELETE', `/api/uploads/${live.id}`)).status).toBe(200);
  }, 60_000);

  it('a replica\'s own timers: it takes over a dead server\'s upload without being asked; the heartbeat marks only its own rows', async () => {
    const data = fs.readFileSync(REAL);
    const u = A().vs.uploads.uploads;
    // A and B sweep only when called; C sweeps every 200 ms (after the sweep of its start, which finds nothing).
    const vs = await openServer({ storeDir: path.join(tmp, 'c'), storage, db, webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1, uploadsTiming: { heartbeatMs: 200, takeOverEveryMs: 200 } });
    const srv = await vs.listen(0, '127.0.0.1');
    await sleep(1000);
    try {
      const c = await create(A(), data.length, { filename: 'orphaned.laz' });
      const id = c.id!;
      const store = await u.shared!.datastore();
      expect(await store.write(Readable.from([data]), u.shared!.keyOf(id), 0)).toBe(data.length);
      // A server of this host (pid 2^22 + 1 is never alive on Linux) took it and died.
      expect(await u.db.update(id, { status: 'verifying', stage: 'verify', worker: 2 ** 22 + 1, host: os.hostname() }, ['uploading'])).toBe(true);
      expect(await settled(A(), id, 30_000)).toMatchObject({ status: 'published', dataset: 'orphaned' });
      expect((await u.db.get(id))!.attempts).toBe(1);
    } finally {
      await srv.close({ graceMs: 100 });
    }
    // The heartbeat: the active rows of that worker on that host, nothing else.
    const rows = await Promise.all(['hb1', 'hb2', 'hb3'].map((n) => create(A(), 1000, { filename: `${n}.laz` })));
    const old = new Date(Date.now() - 60_000).toISOString();
    const set = (i: number, status: string, worker: number, host: string) => u.db.sql.run('UPDATE uploads SET status = ?, worker = ?, host = ?, updated = ? WHERE id = ?', [status, worker, host, old, rows[i].id!]);
    await set(0, 'ingesting', 4242, 'hb-host');
    await set(1, 'ingesting', 4242, 'other-host');
    await set(2, 'failed', 4242, 'hb-host');
    expect(await u.db.heartbeat(4242, 'hb-host')).toBe(1);
    expect((await u.db.get(rows[0].id!))!.updated > old).toBe(true);
    for (const i of [1, 2]) expect((await u.db.get(rows[i].id!))!.updated).toBe(old);
    await u.db.sql.run('UPDATE uploads SET status = ? WHERE id IN (?, ?)', ['failed', rows[0].id!, rows[1].id!]);
  }, 60_000);

  it('the storage unreachable mid-PATCH: a 503 JSON error naming the upload; resumed once it is back', async () => {
    const data = fs.readFileSync(REAL);
    const c = await create(B(), data.length, { filename: 'cut.laz' });
    const id = c.id!;
    expect((await patch(B(), id, 0, data.subarray(0, 200_000))).status).toBe(204);
    // The next PATCH's first half is sent, then the storage goes away, then the rest.
    const r = await patch(B(), id, 200_000, Buffer.alloc(0), { parts: [data.subarray(200_000, 300_000), data.subarray(300_000, 400_000)], between: async () => { await sleep(300); await proxy.cut(); } });
    expect(r.status, r.text).toBe(503);
    expect(r.headers['content-type']).toMatch(/^application\/json/);
    expect(r.body.error.code).toBe('storage_unavailable');
    expect(r.body.error.message).toMatch(new RegExp(`^upload ${id} \\(cut\\.laz\\): the shared storage failed \\(.*ECONNREFUSED`));
    expect(r.text).not.toMatch(/\n\s+at /); // no stack
    // The status API says the same (it asks the storage for the offset), as JSON.
    const s = await request(url(B()), 'GET', `/api/uploads/${id}`);
    expect([s.status, s.body.error?.code]).toEqual([503, 'storage_unavailable']);
    // A creation meanwhile: 503 too, and the upload it had begun ends failed (holding no quota).
    const during = await create(B(), data.length, { filename: 'during.laz' });
    expect([during.status, during.body.error?.code]).toEqual([503, 'storage_unavailable']);
    expect(during.body.error.message).toMatch(/^upload [0-9a-f]{32} \(during\.laz\): the shared storage failed/);
    const mine = (await request(url(A()), 'GET', '/api/uploads')).body.uploads.find((x: any) => x.filename === 'during.laz');
    expect(mine).toMatchObject({ status: 'failed', error: { code: 'interrupted', message: expect.stringMatching(/^during\.laz: the shared storage failed when the upload was created/) } });
    await proxy.restore();
    // Back: the client asks where to resume (@tus/s3-store had taken the short part back for the failed PATCH)…
    const offset = Number((await head(B(), id)).headers['upload-offset']);
    expect(offset).toBeLessThanOrEqual(200_000);
    const rest = await patch(B(), id, offset, data.subarray(offset));
    expect(rest.status, rest.text).toBe(204);
    // …and the bytes are the file's: verified and published.
    expect(await settled(B(), id)).toMatchObject({ status: 'published', dataset: 'cut', pointsTotal: 110_000 });
    await until('the upload\'s objects are removed', async () => (await leftOf(id)).length === 0);
  }, 90_000);
});
