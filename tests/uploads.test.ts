/**
 * Uploads on the real server: tus (tus-js-client in Node, and raw requests) into /api/uploads, interrupted
 * and resumed, with a session cookie + CSRF token or a Bearer token; the ingest each finished upload starts
 * (the uploader's private dataset, CRS override, workspace); bad uploads (not LAS, truncated, header lies,
 * checksum, quota) ending with a clear error and nothing published; a restart in the middle; thumbnails
 * and the library fields of GET /api/datasets.
 */
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import sharp from 'sharp';
import * as tus from 'tus-js-client';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter, readHeader } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { Store } from '@vantage/store';
import { UploadsDb, progressWriter } from '@vantage/uploads';
import { sharedData } from './data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-uploads-'));
const storeDir = path.join(tmp, 'store');
const REAL = sharedData('pdal/autzen_trim.laz');
const haveReal = fs.existsSync(REAL);
const QUOTA = 4 * 2 ** 20;
let vs: VantageServer, srv: RunningServer;
const users: Record<string, { id: string; token: string }> = {};
let generated = '';

interface Res { status: number; headers: http.IncomingHttpHeaders; text: string; body: any }
function request(method: string, p: string, opts: { json?: unknown; raw?: Buffer; headers?: Record<string, string> } = {}): Promise<Res> {
  const headers: Record<string, string> = { ...opts.headers };
  let payload: Buffer | undefined;
  if (opts.json !== undefined) { payload = Buffer.from(JSON.stringify(opts.json)); headers['content-type'] = 'application/json'; }
  if (opts.raw) payload = opts.raw;
  if (payload) headers['content-length'] = String(payload.length);
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const raw = Buffer.concat(chunks);
        let body: any = null;
        try { body = JSON.parse(raw.toString('utf8')); } catch { body = raw; }
        resolve({ status: res.statusCode!, headers: res.headers, text: raw.toString('utf8'), body });
      });
    });
    req.on('error', reject);
    req.end(payload);
  });
}
const bearer = (who: string) => ({ authorization: `Bearer ${users[who].token}` });
const b64 = (s: string) => Buffer.from(s).toString('base64');
const metadataHeader = (m: Record<string, string>) => Object.entries(m).map(([k, v]) => `${k} ${b64(v)}`).join(',');
const endpoint = () => `http://127.0.0.1:${srv.port}/api/uploads`;

/** Uploads with tus-js-client; resolves to the upload's id (the last segment of its URL). */
function tusUpload(data: Buffer, metadata: Record<string, string>, headers: Record<string, string>, o: { uploadUrl?: string; chunkSize?: number; abortAfter?: number } = {}): Promise<{ id: string; url: string; aborted: boolean; firstOffset: number }> {
  return new Promise((resolve, reject) => {
    let firstOffset = -1;
    const up: tus.Upload = new tus.Upload(data, {
      endpoint: endpoint(), uploadUrl: o.uploadUrl, metadata, headers, chunkSize: o.chunkSize ?? 256 * 1024, retryDelays: [],
      onProgress(sent) {
        if (firstOffset < 0) firstOffset = sent;
        if (o.abortAfter !== undefined && sent >= o.abortAfter) {
          void up.abort().then(() => resolve({ id: up.url!.split('/').pop()!, url: up.url!, aborted: true, firstOffset }));
        }
      },
      onSuccess: () => resolve({ id: up.url!.split('/').pop()!, url: up.url!, aborted: false, firstOffset }),
      onError: reject,
    });
    up.start();
  });
}

/** Polls the status API until the upload has ended. */
async function settled(id: string, who = 'alice', timeoutMs = 30_000): Promise<any> {
  const t0 = Date.now();
  for (;;) {
    const r = await request('GET', `/api/uploads/${id}`, { headers: bearer(who) });
    expect(r.status).toBe(200);
    if (['published', 'failed', 'cancelled'].includes(r.body.status)) return r.body;
    if (Date.now() - t0 > timeoutMs) throw new Error(`upload ${id} still ${r.body.status} after ${timeoutMs} ms`);
    await new Promise((res) => setTimeout(res, 50));
  }
}

const uploadsLeft = () => fs.readdirSync(path.join(storeDir, 'files', '.uploads'));

async function start(): Promise<void> {
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineThreads: 1, quotaBytes: QUOTA, ingestWorkers: 2 });
  srv = await vs.listen(0, '127.0.0.1');
}

beforeAll(async () => {
  Store.open(storeDir).close();
  await start();
  for (const [name, role] of [['alice', 'user'], ['bob', 'user'], ['admin', 'admin']] as const) {
    const u = await vs.access.users.create({ username: name, password: `${name} password 42`, role });
    users[name] = { id: u.id, token: (await vs.access.users.createToken(u.id, 'uploads')).token };
  }
  // A generated file without a CRS: 200 m × 100 m of points in UTM-like coordinates.
  generated = path.join(tmp, 'generated-site.las');
  const n = 30_000;
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  for (let i = 0; i < n; i++) { X[i] = (i * 7919) % 20_001; Y[i] = (i * 104_729) % 10_001; Z[i] = 500 + ((i * 31) % 2000); }
  const w = await createPointWriter(generated, { pointFormat: 0, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [400_000, 5_600_000, 0] });
  await w.writeChunk({ count: n, X, Y, Z, attributes: {} });
  await w.close();
});

afterAll(async () => {
  await srv?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('uploads', () => {
  it.skipIf(!haveReal)('a real LAZ, interrupted and resumed over a session cookie + CSRF token, becomes the uploader\'s private dataset', async () => {
    const login = await request('POST', '/api/auth/login', { json: { username: 'alice', password: 'alice password 42' } });
    expect(login.status).toBe(200);
    const cookie = String(login.headers['set-cookie']![0]).split(';')[0];
    const headers = { cookie, 'x-csrf-token': login.body.csrfToken };
    const data = fs.readFileSync(REAL);
    // Without the CSRF token a cookie session may not create an upload.
    const noCsrf = await request('POST', '/api/uploads', { headers: { cookie, 'tus-resumable': '1.0.0', 'upload-length': String(data.length), 'upload-metadata': metadataHeader({ filename: 'autzen_trim.laz' }) } });
    expect(noCsrf.status).toBe(403);
    const first = await tusUpload(data, { filename: 'autzen_trim.laz' }, headers, { chunkSize: 64 * 1024, abortAfter: 200 * 1024 });
    expect(first.aborted).toBe(true);
    const head = await request('HEAD', `/api/uploads/${first.id}`, { headers: { ...headers, 'tus-resumable': '1.0.0' } });
    const offset = Number(head.headers['upload-offset']);
    // The bytes of the chunk in flight when the client gave up may or may not have been kept.
    expect(offset).toBeGreaterThanOrEqual(128 * 1024);
    expect(offset).toBeLessThan(data.length);
    const mid = await request('GET', `/api/uploads/${first.id}`, { headers: bearer('alice') });
    expect(mid.body).toMatchObject({ status: 'uploading', offset, size: data.length, filename: 'autzen_trim.laz' });
    // Another user neither sees nor resumes it.
    expect((await request('GET', `/api/uploads/${first.id}`, { headers: bearer('bob') })).status).toBe(404);
    expect((await request('HEAD', `/api/uploads/${first.id}`, { headers: { ...bearer('bob'), 'tus-resumable': '1.0.0' } })).status).toBe(404);
    expect((await request('HEAD', `/api/uploads/${first.id}`, { headers: { 'tus-resumable': '1.0.0' } })).status).toBe(401);
    // A new client resumes from the server's offset.
    const second = await tusUpload(data, { filename: 'autzen_trim.laz' }, headers, { uploadUrl: first.url, chunkSize: 64 * 1024 });
    expect(second.id).toBe(first.id);
    expect(second.firstOffset).toBeGreaterThanOrEqual(offset); // not from 0
    const done = await settled(first.id);
    expect(done).toMatchObject({ status: 'published', dataset: 'autzen-trim', pointsTotal: 110_000, pointsDone: 110_000, etaSeconds: 0 });
    expect(done.pointsPerSecond).toBeGreaterThan(0);
    expect(done.error).toBeUndefined();
    const id = done.dataset;
    expect(await vs.access.datasets.acl(id)).toMatchObject({ owner: users.alice.id, public: false });
    const mine = await request('GET', `/api/datasets/${id}`, { headers: bearer('alice') });
    expect(mine.status).toBe(200);
    expect(mine.body.pointCount).toBe((await readHeader(REAL)).pointCount);
    expect((await request('GET', `/api/datasets/${id}`, { headers: bearer('bob') })).status).toBe(404);
    expect((await request('GET', `/api/datasets/${id}`)).status).toBe(404);
    // The library fields.
    const item = (await request('GET', '/api/datasets', { headers: bearer('alice') })).body.datasets.find((d: any) => d.id === id);
    const m = vs.store.getDataset(id)!;
    expect(item).toMatchObject({ owner: users.alice.id, ownerName: 'alice', points: 110_000, pointCount: 110_000, bytes: m.bytes, createdAt: m.createdAt });
    expect(item.crs.name).toMatch(/^EPSG:\d+$|\S/);
    expect(item.areaM2).toBeCloseTo((m.max[0] - m.min[0]) * (m.max[1] - m.min[1]) * 0.3048 ** 2, -1); // autzen: international feet
    expect(item.thumbnail).toBe(`/api/datasets/${id}/thumbnail?v=${m.dir.split('@')[1]}`);
    // The thumbnail: a WebP of 256 pixels along the longer side, the extent's aspect kept; its ETag revalidates.
    const th = await request('GET', item.thumbnail, { headers: bearer('alice') });
    expect(th.status).toBe(200);
    expect(th.headers['content-type']).toBe('image/webp');
    expect(th.headers['cache-control']).toBe('private, no-cache');
    const info = await sharp(th.body as Buffer).metadata();
    expect(info.format).toBe('webp');
    const aspect = (m.max[0] - m.min[0]) / (m.max[1] - m.min[1]);
    expect([info.width, info.height]).toEqual(aspect >= 1 ? [256, Math.round(256 / aspect)] : [Math.round(256 * aspect), 256]);
    expect((await request('GET', item.thumbnail, { headers: { ...bearer('alice'), 'if-none-match': String(th.headers.etag) } })).status).toBe(304);
    expect((await request('GET', item.thumbnail, { headers: bearer('bob') })).status).toBe(404);
    // The uploaded bytes are gone once published; a client resuming it learns it is complete.
    expect(uploadsLeft().filter((f) => f.startsWith(first.id))).toEqual([]);
    const after = await request('HEAD', `/api/uploads/${first.id}`, { headers: { ...headers, 'tus-resumable': '1.0.0' } });
    expect([after.status, after.headers['upload-offset'], after.headers['upload-length']]).toEqual([200, String(data.length), String(data.length)]);
  });

  it('a generated LAS over a Bearer token: CRS override, name, checksum and workspace applied', async () => {
    const ws = await request('POST', '/api/workspaces', { headers: bearer('alice'), json: { name: 'Site survey', datasets: [] } });
    expect(ws.status).toBe(201);
    const data = fs.readFileSync(generated);
    const sha256 = createHash('sha256').update(data).digest('hex');
    const up = await tusUpload(data, { filename: 'generated-site.las', name: 'Generated site', crs: 'EPSG:25832', sha256, workspace: ws.body.id }, bearer('alice'));
    const done = await settled(up.id);
    expect(done).toMatchObject({ status: 'published', dataset: 'generated-site', crs: 'EPSG:25832', name: 'Generated site', workspace: ws.body.id });
    const m = vs.store.getDataset('generated-site')!;
    expect(m).toMatchObject({ pointCount: 30_000, name: 'Generated site', frame: 'wgs84' });
    expect(m.crs).toMatchObject({ epsg: 25832, source: 'override' });
    expect(m.crs.wkt).toMatch(/UTM zone 32N/);
    const item = (await request('GET', '/api/datasets', { headers: bearer('alice') })).body.datasets.find((d: any) => d.id === 'generated-site');
    expect(item.crs.name).toBe('EPSG:25832');
    expect(item.areaM2).toBeCloseTo(200 * 100, 0);
    expect((await request('GET', `/api/workspaces/${ws.body.id}`, { headers: bearer('alice') })).body.datasets).toEqual(['generated-site']);
    // No RGB: an elevation ramp, 256 × 128 for the 2:1 extent.
    const info = await sharp((await request('GET', item.thumbnail, { headers: bearer('alice') })).body as Buffer).metadata();
    expect([info.format, info.width, info.height]).toEqual(['webp', 256, 128]);
    // Someone holding a share link of the workspace sees it too, also from an <img> (the token in the query).
    const link = (await request('POST', `/api/workspaces/${ws.body.id}/links`, { headers: bearer('alice'), json: { scope: 'view' } })).body.token;
    expect((await request('GET', item.thumbnail)).status).toBe(404);
    expect((await request('GET', `${item.thumbnail}&share=${link}`)).status).toBe(200);
    expect((await request('GET', item.thumbnail, { headers: { 'x-vantage-share': link } })).status).toBe(200);
    expect((await request('GET', `${item.thumbnail}&share=vl_nonsense`)).status).toBe(404);
    // The same file again gets a new id: nothing is replaced.
    const again = await settled((await tusUpload(data, { filename: 'generated-site.las' }, bearer('alice'))).id);
    expect(again.dataset).toBe('generated-site-2');
    expect(vs.store.getDataset('generated-site')!.dir).toBe(m.dir);
  });

  it('bad uploads end failed with a clear error naming the file and field, and publish nothing', async () => {
    const before = vs.store.listDatasets().map((d) => d.id);
    const las = fs.readFileSync(generated);
    const lie = Buffer.from(las);
    lie.writeUInt32LE(60_000, 107); // the header claims twice the points the file holds
    const garbage = Buffer.from(las);
    garbage.fill(0xff, 94, 110); // header size, offsets, point format: noise
    const cases: [string, Buffer, Record<string, string>, string, RegExp][] = [
      ['notes.las', Buffer.from('these are my field notes, not a point cloud\n'.repeat(20)), {}, 'not_las', /^notes\.las: signature: .*not a LAS or LAZ file/],
      ['lies.las', lie, {}, 'truncated', /^lies\.las: pointCount: header says 60000 points but it holds only 30000/],
      ['garbage.las', garbage, {}, 'invalid_file', /^garbage\.las: \w+: /],
      ['damaged.las', las, { sha256: 'ab'.repeat(32) }, 'checksum_mismatch', /^damaged\.las: sha256: the file received hashes to [0-9a-f]{64}, not abab/],
    ];
    if (haveReal) cases.push(['cut.laz', fs.readFileSync(REAL).subarray(0, 300_000), {}, 'truncated', /^cut\.laz: chunk table: .*truncated/]);
    for (const [filename, data, extra, code, message] of cases) {
      const up = await tusUpload(data, { filename, ...extra }, bearer('alice'));
      const done = await settled(up.id);
      expect(done.status, filename).toBe('failed');
      expect(done.error.code, filename).toBe(code);
      expect(done.error.message, filename).toMatch(message);
      expect(done.error.message).not.toContain(storeDir);
      expect(done.dataset).toBeUndefined();
      expect(uploadsLeft().filter((f) => f.startsWith(up.id)), filename).toEqual([]);
    }
    expect(vs.store.listDatasets().map((d) => d.id)).toEqual(before);
    const mine = (await request('GET', '/api/uploads', { headers: bearer('alice') })).body.uploads;
    expect(mine.filter((u: any) => u.status === 'failed').map((u: any) => u.filename).sort()).toEqual(cases.map((c) => c[0]).sort());
    expect((await request('GET', '/api/uploads', { headers: bearer('bob') })).body.uploads).toEqual([]);
  });

  it('refuses at creation: anonymous (401), over the quota (413), bad metadata (400); DELETE cancels', async () => {
    const create = (headers: Record<string, string>, len: number, md: Record<string, string>) =>
      request('POST', '/api/uploads', { headers: { ...headers, 'tus-resumable': '1.0.0', 'upload-length': String(len), 'upload-metadata': metadataHeader(md) } });
    const anon = await create({}, 1000, { filename: 'a.laz' });
    expect(anon.status).toBe(401);
    expect(anon.body.error.code).toBe('unauthorized');
    const over = await create(bearer('bob'), QUOTA + 1, { filename: 'big.laz' });
    expect(over.status).toBe(413);
    expect(over.body.error).toMatchObject({ code: 'payload_too_large', quotaBytes: QUOTA });
    expect(over.body.error.message).toMatch(/over your quota of 4194304 bytes/);
    for (const [md, field] of [[{}, 'filename'], [{ filename: 'notes.txt' }, 'filename'], [{ filename: 'a.laz', crs: 'EPSG:999999' }, 'crs'], [{ filename: 'a.laz', sha256: 'xyz' }, 'sha256'], [{ filename: 'a.laz', workspace: 'nosuchws' }, 'workspace']] as const) {
      const r = await create(bearer('bob'), 1000, md);
      expect(r.status, JSON.stringify(md)).toBe(field === 'workspace' ? 404 : 400);
      expect(r.body.error.message).toMatch(new RegExp(`^Upload-Metadata ${field}: `));
    }
    // Two uploads of 3 MiB: the second would pass the 4 MiB quota while the first is unfinished.
    const a = await create(bearer('bob'), 3 * 2 ** 20, { filename: 'part.laz' });
    expect(a.status).toBe(201);
    const id = String(a.headers.location).split('/').pop()!;
    expect((await create(bearer('bob'), 3 * 2 ** 20, { filename: 'part2.laz' })).status).toBe(413);
    const chunk = await request('PATCH', `/api/uploads/${id}`, { headers: { ...bearer('bob'), 'tus-resumable': '1.0.0', 'upload-offset': '0', 'content-type': 'application/offset+octet-stream' }, raw: Buffer.alloc(1000, 1) });
    expect(chunk.status).toBe(204);
    expect(chunk.headers['upload-offset']).toBe('1000');
    expect((await request('DELETE', `/api/uploads/${id}`, { headers: bearer('alice') })).status).toBe(404);
    const del = await request('DELETE', `/api/uploads/${id}`, { headers: bearer('bob') });
    expect(del.status).toBe(200);
    expect(del.body).toMatchObject({ status: 'cancelled', error: { code: 'cancelled' } });
    expect(uploadsLeft().filter((f) => f.startsWith(id))).toEqual([]);
    expect((await request('DELETE', `/api/uploads/${id}`, { headers: bearer('bob') })).status).toBe(409);
    expect((await request('HEAD', `/api/uploads/${id}`, { headers: { ...bearer('bob'), 'tus-resumable': '1.0.0' } })).status).toBe(404);
    expect((await request('PATCH', `/api/uploads/${id}`, { headers: { ...bearer('bob'), 'tus-resumable': '1.0.0', 'upload-offset': '1000', 'content-type': 'application/offset+octet-stream' }, raw: Buffer.alloc(10) })).status).toBe(409);
    // The quota it held is free again.
    const part3 = await create(bearer('bob'), 3 * 2 ** 20, { filename: 'part3.laz' });
    expect(part3.status).toBe(201);
    // Abandoned uploads are given up after a week without bytes, and free their quota.
    const id3 = String(part3.headers.location).split('/').pop()!;
    expect(await vs.uploads.uploads.expire(Date.now() + 6 * 86_400_000)).toEqual([]);
    expect(await vs.uploads.uploads.expire(Date.now() + 8 * 86_400_000)).toContain(id3);
    const gone = (await request('GET', `/api/uploads/${id3}`, { headers: bearer('bob') })).body;
    expect(gone).toMatchObject({ status: 'cancelled', error: { code: 'expired', message: 'part3.laz: no bytes arrived for 7 days: the upload was given up; start it again' } });
    expect((await create(bearer('bob'), 3 * 2 ** 20, { filename: 'part4.laz' })).status).toBe(201);
  });

  it('is in the OpenAPI document', async () => {
    const doc = (await request('GET', '/api/openapi.json')).body;
    expect(Object.keys(doc.paths)).toEqual(expect.arrayContaining(['/api/uploads', '/api/uploads/{id}', '/api/datasets/{id}/thumbnail']));
    expect(Object.keys(doc.paths['/api/uploads/{id}']).sort()).toEqual(['delete', 'get', 'patch']);
    expect(doc.paths['/api/uploads'].post.summary).toMatch(/tus/);
  });

  it('survives a restart: a half-sent upload resumes at its offset, an interrupted ingest is done again', async () => {
    const data = fs.readFileSync(generated);
    const half = Math.floor(data.length / 2);
    const a = await request('POST', '/api/uploads', { headers: { ...bearer('alice'), 'tus-resumable': '1.0.0', 'upload-length': String(data.length), 'upload-metadata': metadataHeader({ filename: 'restart.las' }) } });
    const id = String(a.headers.location).split('/').pop()!;
    const patch = (from: number, to: number) => request('PATCH', `/api/uploads/${id}`, { headers: { ...bearer('alice'), 'tus-resumable': '1.0.0', 'upload-offset': String(from), 'content-type': 'application/offset+octet-stream' }, raw: data.subarray(from, to) });
    expect((await patch(0, half)).status).toBe(204);
    await srv.close();
    await start();
    const head = await request('HEAD', `/api/uploads/${id}`, { headers: { ...bearer('alice'), 'tus-resumable': '1.0.0' } });
    expect(head.headers['upload-offset']).toBe(String(half));
    expect((await patch(half, data.length)).status).toBe(204);
    // Stop at once, while the upload is verified or ingested: the next server finishes the job.
    await srv.close();
    await start();
    const done = await settled(id);
    expect(done).toMatchObject({ status: 'published', dataset: 'restart' });
    expect(vs.store.getDataset('restart')!.pointCount).toBe(30_000);
    expect((await vs.access.datasets.acl('restart')).owner).toBe(users.alice.id);
    // One that a dead server process (pid 2^22 + 1 is never alive on Linux) left ingesting for the third time
    // is given up, not run into the ground at every start.
    const b = await request('POST', '/api/uploads', { headers: { ...bearer('alice'), 'tus-resumable': '1.0.0', 'upload-length': String(data.length), 'upload-metadata': metadataHeader({ filename: 'crashes.las' }) } });
    const crash = String(b.headers.location).split('/').pop()!;
    await vs.uploads.uploads.db.update(crash, { status: 'ingesting', worker: 2 ** 22 + 1, attempts: 2 });
    await srv.close();
    await start();
    expect(await settled(crash)).toMatchObject({ status: 'failed', error: { code: 'interrupted', message: expect.stringMatching(/^crashes\.las: the server stopped during its verification or ingest 3 times/) } });
    expect(uploadsLeft().filter((f) => f.startsWith(crash))).toEqual([]);
  });
});

describe('ingest options behind uploads', () => {
  it('refuses a CRS override it cannot use before reading anything; thumbnail: false stores none (the route says why)', async () => {
    await expect(ingest(storeDir, [generated], { id: 'bad-crs', crs: 'EPSG:999999' })).rejects.toThrow('Invalid CRS override: crs: EPSG:999999 is not a known EPSG code');
    await expect(ingest(storeDir, [generated], { id: 'bad-crs', crs: 'EPSG:5703' })).rejects.toThrow(/NAVD88 height.*not a projected or geographic CRS/);
    expect(vs.store.hasDataset('bad-crs')).toBe(false);
    const r = await ingest(storeDir, [generated], { id: 'no-thumb', thumbnail: false, workers: 1 });
    expect(r.dataset.thumbnail).toBeUndefined();
    expect(fs.existsSync(path.join(storeDir, 'datasets', r.dataset.dir, 'thumbnail.webp'))).toBe(false);
    await vs.access.datasets.set('no-thumb', { public: true });
    const item = (await request('GET', '/api/datasets')).body.datasets.find((d: any) => d.id === 'no-thumb');
    expect(item).toMatchObject({ thumbnail: null, owner: null, crs: { name: null } });
    expect(item.areaM2).toBeNull(); // no CRS: no unit to measure it in
    const th = await request('GET', '/api/datasets/no-thumb/thumbnail');
    expect(th.status).toBe(404);
    expect(th.body.error.message).toMatch(/has no thumbnail: it was ingested before thumbnails/);
  });
});

describe('ingest progress', () => {
  it('is one pointsDone figure over the phases with points/s and ETA, and a cancel in the database stops the next step', async () => {
    const db = UploadsDb.openFile(path.join(tmp, 'progress.sqlite'));
    await db.insert({ id: 'p1', userId: 'u', username: 'u', filename: 'a.las', size: 1, name: null, crs: null, sha256: null, workspace: null });
    await db.update('p1', { status: 'ingesting' });
    const report = progressWriter(db, 'p1', 1000);
    report({ phase: 'distribute', done: 500, total: 1000, unit: 'points' });
    await report.flush();
    // Half of the distribution (5 % to 55 % of the whole): 30 %; too early for a rate.
    expect(await db.get('p1')).toMatchObject({ stage: 'distribute', pointsDone: 300, pointsTotal: 1000, pointsPerSecond: null, etaSeconds: null });
    report({ phase: 'distribute', done: 600, total: 1000, unit: 'points' }); // within half a second: not written
    await report.flush();
    expect((await db.get('p1'))!.pointsDone).toBe(300);
    await new Promise((r) => setTimeout(r, 300));
    report({ phase: 'build', done: 1, total: 2, unit: 'chunks' }); // half the build (60 % to 95 %)
    await report.flush();
    const row = (await db.get('p1'))!;
    expect(row).toMatchObject({ stage: 'build', pointsDone: 775 });
    expect(row.pointsPerSecond).toBeGreaterThan(0);
    expect(row.etaSeconds).toBeCloseTo(225 / row.pointsPerSecond!, 0);
    await db.update('p1', { status: 'cancelled' });
    expect(() => report({ phase: 'top', done: 0, total: 1, unit: 'chunks' })).toThrow('cancelled by the user');
    await db.close();
  });
});
