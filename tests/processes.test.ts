/**
 * OGC API - Processes on the Vantage server: process list and descriptions, synchronous and asynchronous
 * execution, job status/results/dismiss/pause/resume, input validation and the data-root check for file
 * inputs, and recovery of interrupted jobs by the next server on the same store.
 *
 * Most tests use small test-only node types (a point generator, a slow pass-through, a failing filter, a
 * JSON writer) registered beside the built-in ones; the LAS tests read a copy of autzen_trim.las.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it, vi } from 'vitest';
import { z } from 'zod';
import { readHeader } from '@vantage/las';
import { builtinRegistry, defineNode, type NodeRegistry, type PointPackage } from '@vantage/pipeline';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { Store } from '@vantage/store';
import { REPO_ROOT, sharedData } from './data.ts';

// filters.outliers needs SorStatistics and KnnKernel.knnMeanDistances from @vantage/wasm-kernels, which are
// being finished in parallel: until they are there, the real outliers run below is skipped (reason printed).
const kernelsMissing = await (async (): Promise<string> => {
  const wk: Record<string, unknown> = await import('@vantage/wasm-kernels');
  if (!('SorStatistics' in wk)) return '@vantage/wasm-kernels does not export SorStatistics yet';
  try {
    const k = await (wk.loadKernel as (n: string) => Promise<Record<string, unknown>>)('knn');
    if (typeof k.knnMeanDistances !== 'function') return 'KnnKernel.knnMeanDistances is missing';
  } catch (e) {
    return `the knn kernel does not load: ${(e as Error).message}`;
  }
  return '';
})();
if (kernelsMissing) console.warn(`processes.test: skipping the real outliers run: ${kernelsMissing}`);

// ---------------------------------------------------------------------------------------------------------
// Test-only nodes and plans

const sleep = (ms: number) => new Promise((r) => setTimeout(r, ms));

const genReader = defineNode({
  type: 'readers.gen', kind: 'reader', description: 'test: count synthetic points along X',
  options: z.object({ count: z.number().int().min(1).max(10_000_000).default(1000).describe('points to generate') }).strict(),
  inputs: {}, outputs: { out: 'points' }, requires: [], produces: ['X', 'Y', 'Z'],
  create(o) {
    return {
      open: () => ({
        out: {
          pointCount: o.count, scale: [0.01, 0.01, 0.01], offset: [0, 0, 0], min: [0, 0, 0], max: [o.count * 0.01, 0, 0],
          dimensions: [{ name: 'classification', type: 'u8' }], pointFormat: 0, crs: { source: 'none' }, source: { kind: 'derived', from: 'test' },
        },
      }),
      async run(io) {
        let seq = 0;
        for (let start = 0; start < o.count;) {
          const n = Math.min(io.maxPackagePoints, o.count - start);
          const X = new Int32Array(n).map((_, i) => start + i);
          await io.emit({ seq: seq++, start, count: n, X, Y: new Int32Array(n), Z: new Int32Array(n), attributes: { classification: new Uint8Array(n) } });
          start += n;
          io.report('generating', start / o.count);
        }
        io.result({ points: o.count });
      },
    };
  },
});

const slowFilter = defineNode({
  type: 'filters.slow', kind: 'filter', description: 'test: passes packages on, waiting delayMs before each',
  options: z.object({ delayMs: z.number().int().min(0).max(10_000).default(100).describe('wait per package') }).strict(),
  inputs: { in: 'points' }, outputs: { out: 'points' }, requires: [], produces: [],
  create(o) {
    return {
      open: (inputs) => ({ out: inputs.in }),
      async run(io) {
        for await (const pkg of io.input()) {
          await sleep(o.delayMs);
          await io.checkpoint();
          await io.emit(pkg);
        }
      },
    };
  },
});

const failFilter = defineNode({
  type: 'filters.fail', kind: 'filter', description: 'test: fails at the first package',
  options: z.object({ message: z.string().default('boom').describe('error message') }).strict(),
  inputs: { in: 'points' }, outputs: { out: 'points' }, requires: [], produces: [],
  create(o) {
    return {
      open: (inputs) => ({ out: inputs.in }),
      async run(io) {
        for await (const _ of io.input()) throw new Error(o.message);
      },
    };
  },
});

const jsonWriter = defineNode({
  type: 'writers.json', kind: 'writer', description: 'test: writes {points, sumX} to a JSON file when the run succeeded',
  options: z.object({ path: z.string().min(1).describe('output JSON file') }).strict(),
  inputs: { in: 'points' }, outputs: {}, requires: [], produces: [],
  create(o) {
    let points = 0, sumX = 0;
    return {
      open: () => ({}),
      async run(io) {
        for await (const pkg of io.input() as AsyncIterable<PointPackage>) {
          points += pkg.count;
          for (let i = 0; i < pkg.count; i++) sumX += pkg.X[i];
        }
        io.result({ path: o.path, points });
      },
      async commit() {
        fs.writeFileSync(o.path, JSON.stringify({ points, sumX }));
      },
    };
  },
});

function testRegistry(): NodeRegistry {
  return builtinRegistry().register(genReader as never).register(slowFilter as never).register(failFilter as never).register(jsonWriter as never);
}

const chain = (...ids: string[]) => ids.slice(1).map((to, i) => ({ from: ids[i], to }));
const PLANS: Record<string, unknown> = {
  gen: {
    name: 'Generate', description: 'test: generate points and write a JSON summary',
    nodes: [{ id: 'read', type: 'readers.gen', options: { count: 1000 } }, { id: 'write', type: 'writers.json' }],
    connections: chain('read', 'write'),
  },
  slow: {
    name: 'Slow', settings: { maxPackagePoints: 100 },
    nodes: [{ id: 'read', type: 'readers.gen', options: { count: 2000 } }, { id: 'slow', type: 'filters.slow', options: { delayMs: 100 } }, { id: 'write', type: 'writers.json' }],
    connections: chain('read', 'slow', 'write'),
  },
  fails: {
    nodes: [{ id: 'read', type: 'readers.gen' }, { id: 'fail', type: 'filters.fail', options: { message: 'the test node failed on purpose' } }, { id: 'write', type: 'writers.json' }],
    connections: chain('read', 'fail', 'write'),
  },
  copy: {
    name: 'Copy LAS', description: 'readers.las to writers.las',
    nodes: [{ id: 'read', type: 'readers.las' }, { id: 'write', type: 'writers.las' }],
    connections: chain('read', 'write'),
  },
};

// ---------------------------------------------------------------------------------------------------------
// Fixtures and HTTP helpers

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-processes-'));
const plansDir = path.join(tmp, 'plans');
const lasSource = sharedData('pdal/autzen_trim.las');
fs.mkdirSync(plansDir, { recursive: true });
for (const [id, plan] of Object.entries(PLANS)) fs.writeFileSync(path.join(plansDir, `${id}.json`), JSON.stringify(plan, null, 2));

/** An empty store with a files/ folder holding a copy of autzen_trim.las. */
function makeStore(name: string): string {
  const dir = path.join(tmp, name);
  Store.open(dir, { create: true }).close();
  fs.mkdirSync(path.join(dir, 'files'), { recursive: true });
  fs.copyFileSync(lasSource, path.join(dir, 'files', 'autzen.las'));
  return dir;
}

async function start(storeDir: string, extra: Partial<Parameters<typeof createServer>[0]> = {}): Promise<{ server: VantageServer; running: RunningServer; port: number }> {
  const server = createServer({
    storeDir, webRoot: path.join(tmp, 'no-web-build'), pipelineDirs: [path.join(REPO_ROOT, 'pipelines'), plansDir], registry: testRegistry(),
    pipelineThreads: 2, ...extra,
  });
  const running = await server.listen(0, '127.0.0.1');
  // Executing processes needs a user: every request of these tests carries an API token of one.
  const users = server.access.users;
  const u = users.byName('tester') ?? await users.create({ username: 'tester', password: 'a long test password', role: 'user' });
  tokens.set(running.port, users.createToken(u.id, 'processes test').token);
  return { server, running, port: running.port };
}

/** API token per server port (see start). */
const tokens = new Map<number, string>();

interface Res { status: number; headers: http.IncomingHttpHeaders; text: string; body: any }

function request(port: number, method: string, p: string, opts: { json?: unknown; body?: string | Buffer; headers?: Record<string, string> } = {}): Promise<Res> {
  const headers: Record<string, string> = { ...opts.headers };
  if (tokens.has(port) && !Object.keys(headers).some((h) => h.toLowerCase() === 'authorization')) headers.authorization = `Bearer ${tokens.get(port)}`;
  let payload: Buffer | undefined;
  if (opts.json !== undefined) { payload = Buffer.from(JSON.stringify(opts.json)); headers['content-type'] ??= 'application/json'; }
  if (opts.body !== undefined) payload = Buffer.from(opts.body);
  if (payload) headers['content-length'] = String(payload.length);
  return new Promise((resolve, reject) => {
    let answered = false;
    const req = http.request({ host: '127.0.0.1', port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        answered = true;
        const text = Buffer.concat(chunks).toString('utf8');
        let body: unknown;
        try { body = JSON.parse(text); } catch { body = undefined; }
        resolve({ status: res.statusCode!, headers: res.headers, text, body });
      });
    });
    // A server that refuses a large body answers before reading it; writing the rest may then fail.
    req.on('error', (e) => { if (!answered) setTimeout(() => { if (!answered) reject(e); }, 500); });
    req.end(payload);
  });
}

async function until<T>(what: string, f: () => Promise<T | undefined | false>, timeoutMs = 60_000): Promise<T> {
  const t0 = Date.now();
  for (;;) {
    const v = await f();
    if (v) return v;
    if (Date.now() - t0 > timeoutMs) throw new Error(`timed out waiting for ${what}`);
    await sleep(100);
  }
}

const OGC_EXC = 'http://www.opengis.net/def/exceptions/ogcapi-processes-1/1.0/';

/** `echoed`: values the client sent, which the message may quote back (they are not server internals). */
function expectException(r: Res, status: number, name?: string, echoed: string[] = []): any {
  expect(r.status, r.text).toBe(status);
  expect(r.headers['content-type']).toMatch(/^application\/(problem\+)?json/);
  const e = r.body;
  expect(e.type).toMatch(new RegExp(`^${OGC_EXC.replace(/[./]/g, '\\$&')}[a-z-]+$`));
  if (name) expect(e.type).toBe(OGC_EXC + name);
  expect(e.status).toBe(status);
  expect(typeof e.title).toBe('string');
  expect(typeof e.detail).toBe('string');
  let text = r.text;
  for (const v of echoed) text = text.split(JSON.stringify(JSON.stringify(v)).slice(1, -1)).join('');
  expect(text).not.toMatch(/\n\s+at |\bat [A-Za-z.]+ \(|node:internal|\.ts:\d+/); // no stack trace
  expect(text).not.toContain(tmp); // no server paths
  expect(text).not.toContain(REPO_ROOT);
  expect(text).not.toMatch(/SQLITE|SELECT |INSERT /);
  return e;
}

// ---------------------------------------------------------------------------------------------------------

describe('OGC API - Processes', () => {
  let storeDir: string;
  let srv: { server: VantageServer; running: RunningServer; port: number };
  const call = (method: string, p: string, opts?: Parameters<typeof request>[3]) => request(srv.port, method, p, opts);
  const execute = (id: string, inputs: Record<string, unknown>, headers: Record<string, string> = {}) =>
    call('POST', `/processes/${id}/execution`, { json: { inputs }, headers });
  const jobCount = async () => (await call('GET', '/jobs?limit=1000')).body.numberReturned as number;
  const file = (rel: string) => path.join(storeDir, rel);

  beforeAll(async () => {
    storeDir = makeStore('store');
    srv = await start(storeDir);
  });

  afterAll(async () => {
    await srv?.running.close();
  });

  it('lists the conformance classes', async () => {
    const r = await call('GET', '/conformance');
    expect(r.status).toBe(200);
    expect(r.body.conformsTo).toContain('http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/core');
    expect(r.body.conformsTo).toContain('http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/dismiss');
  });

  it('lists the processes with links', async () => {
    const r = await call('GET', '/processes');
    expect(r.status).toBe(200);
    expect(r.headers['content-type']).toMatch(/^application\/json/);
    const ids = r.body.processes.map((p: any) => p.id);
    expect(ids).toEqual(expect.arrayContaining(['outliers', 'gen', 'slow', 'fails', 'copy']));
    const o = r.body.processes.find((p: any) => p.id === 'outliers');
    expect(o.title).toBe('Statistical outlier removal');
    expect(o.version).toBe('1.0.0');
    expect(o.jobControlOptions).toEqual(expect.arrayContaining(['sync-execute', 'async-execute', 'dismiss']));
    expect(o.inputs).toBeUndefined(); // summaries only
    expect(o.links).toEqual(expect.arrayContaining([
      expect.objectContaining({ rel: 'self', href: '/processes/outliers' }),
      expect.objectContaining({ rel: 'http://www.opengis.net/def/rel/ogc/1.0/execute', href: '/processes/outliers/execution' }),
    ]));
    expect(r.body.links).toEqual(expect.arrayContaining([expect.objectContaining({ rel: 'self', href: '/processes' })]));
  });

  it('describes a process: inputs "node.option" with schemas and defaults, outputs', async () => {
    const r = await call('GET', '/processes/outliers');
    expect(r.status).toBe(200);
    const d = r.body;
    expect(d.id).toBe('outliers');
    expect(d.inputs['read.path']).toMatchObject({ minOccurs: 1, maxOccurs: 1, schema: { type: 'string' } });
    expect(d.inputs['write.path']).toMatchObject({ minOccurs: 1, schema: { type: 'string' } });
    expect(d.inputs['outliers.k']).toMatchObject({ minOccurs: 0, schema: { type: 'integer', default: 8 } });
    expect(d.inputs['outliers.method'].schema.enum).toEqual(['statistical', 'radius']);
    expect(Object.keys(d.outputs)).toEqual(expect.arrayContaining(['write', 'summary']));
    expect(d.links).toEqual(expect.arrayContaining([expect.objectContaining({ rel: 'http://www.opengis.net/def/rel/ogc/1.0/execute' })]));

    expectException(await call('GET', '/processes/nope'), 404, 'no-such-process');
    expectException(await call('GET', '/processes/Not%20An%20Id'), 404, 'no-such-process');
    expectException(await call('GET', `/processes/${'a'.repeat(65)}`), 404, 'no-such-process');
    expectException(await call('PUT', '/processes'), 405, 'method-not-allowed');
    expectException(await call('GET', '/processes/outliers/nothing-here'), 404);
  });

  it('executes synchronously: 200 with the results; the output file exists', async () => {
    const before = await jobCount();
    const r = await execute('gen', { 'read.count': 500, 'write.path': 'files/gen.json' });
    expect(r.status, r.text).toBe(200);
    expect(r.body.status).toBe('successful');
    expect(r.body.processID).toBe('gen');
    expect(r.body.jobID).toMatch(/^[0-9a-f-]{36}$/);
    expect(r.body.outputs.write).toEqual({ path: file('files/gen.json'), points: 500 });
    expect(r.body.outputs.read).toEqual({ points: 500 });
    expect(r.body.outputs.summary.nodes.map((n: any) => n.id)).toEqual(['read', 'write']);
    expect(r.headers['content-location']).toBe(`/jobs/${r.body.jobID}/results`);
    expect(JSON.parse(fs.readFileSync(file('files/gen.json'), 'utf8'))).toEqual({ points: 500, sumX: (499 * 500) / 2 });
    expect(await jobCount()).toBe(before + 1);
    const j = await call('GET', `/jobs/${r.body.jobID}`);
    expect(j.body).toMatchObject({ jobID: r.body.jobID, processID: 'gen', type: 'process', status: 'successful', progress: 100 });
    // Qualified input values ({ "value": … }) work too.
    const q = await execute('gen', { 'read.count': { value: 3 }, 'write.path': { value: 'files/gen3.json', mediaType: 'text/plain' } });
    expect(q.status, q.text).toBe(200);
    expect(q.body.outputs.write.points).toBe(3);
  });

  it('executes a real LAS copy synchronously (readers.las → writers.las)', async () => {
    const r = await execute('copy', { 'read.path': 'files/autzen.las', 'write.path': 'files/copy.las' });
    expect(r.status, r.text).toBe(200);
    const h = await readHeader(lasSource);
    expect(r.body.outputs.write.points).toBe(h.pointCount);
    expect((await readHeader(file('files/copy.las'))).pointCount).toBe(h.pointCount);
  });

  it.skipIf(!!kernelsMissing)(`runs pipelines/outliers.json on autzen_trim.las${kernelsMissing ? ` (skipped: ${kernelsMissing})` : ''}`, async () => {
    const r = await execute('outliers', { 'read.path': 'files/autzen.las', 'write.path': 'files/autzen-sor.las', 'outliers.k': 8 });
    expect(r.status, r.text).toBe(200);
    const h = await readHeader(lasSource);
    expect(r.body.outputs.write.points).toBe(h.pointCount);
    expect(r.body.outputs.outliers.outliers).toBeGreaterThan(0);
    expect(r.body.outputs.outliers.outliers).toBeLessThan(h.pointCount / 10);
    expect((await readHeader(file('files/autzen-sor.las'))).pointCount).toBe(h.pointCount);
  });

  it('answers a failed synchronous job with 500 and the job\'s message', async () => {
    const r = await execute('fails', { 'write.path': 'files/never.json' });
    const e = expectException(r, 500, 'job-failed');
    expect(e.detail).toContain('the test node failed on purpose');
    expect(e.jobID).toMatch(/^[0-9a-f-]{36}$/);
    expect(fs.existsSync(file('files/never.json'))).toBe(false);
    expect((await call('GET', `/jobs/${e.jobID}`)).body.status).toBe('failed');
    const res = expectException(await call('GET', `/jobs/${e.jobID}/results`), 500, 'job-failed');
    expect(res.detail).toContain('the test node failed on purpose');
    // Messages naming files show them relative to the data folder.
    const m = expectException(await execute('copy', { 'read.path': 'files/missing.las', 'write.path': 'files/m.las' }), 500, 'job-failed');
    expect(m.detail).toContain('files/missing.las');
    expect((await call('GET', `/jobs/${m.jobID}`)).text).not.toContain(tmp);
  });

  it('executes asynchronously with Prefer: respond-async: 201 + Location, status, results', async () => {
    const r = await execute('slow', { 'write.path': 'files/slow.json' }, { Prefer: 'respond-async' });
    expect(r.status, r.text).toBe(201);
    expect(r.headers['preference-applied']).toBe('respond-async');
    const loc = r.headers.location!;
    expect(loc).toMatch(/^\/jobs\/[0-9a-f-]{36}$/);
    expect(['accepted', 'running']).toContain(r.body.status);
    expect(r.body.jobID).toBe(loc.slice(6));
    // Not ready while it runs.
    const nr = expectException(await call('GET', `${loc}/results`), 404, 'result-not-ready');
    expect(nr.jobID).toBe(r.body.jobID);
    const running = await call('GET', loc);
    expect(running.body.status).toBe('running');
    expect(running.body.links.some((l: any) => l.rel === 'http://www.opengis.net/def/rel/ogc/1.0/results')).toBe(false);
    const done = await until('the job to succeed', async () => { const s = await call('GET', loc); return s.body.status === 'successful' && s.body; });
    expect(done.progress).toBe(100);
    expect(done.finished).toBeTruthy();
    expect(done.links).toEqual(expect.arrayContaining([expect.objectContaining({ rel: 'http://www.opengis.net/def/rel/ogc/1.0/results', href: `${loc}/results` })]));
    const res = await call('GET', `${loc}/results`);
    expect(res.status).toBe(200);
    expect(res.body.outputs.write).toEqual({ path: file('files/slow.json'), points: 2000 });
    expect(fs.existsSync(file('files/slow.json'))).toBe(true);
  });

  it('dismisses a running job (DELETE): status dismissed, no output', async () => {
    const r = await execute('slow', { 'read.count': 5000, 'write.path': 'files/dismissed.json' }, { Prefer: 'respond-async' });
    expect(r.status).toBe(201);
    const loc = r.headers.location!;
    await until('progress', async () => (await call('GET', loc)).body.progress > 0);
    const d = await call('DELETE', loc);
    expect(d.status, d.text).toBe(200);
    expect(d.body.status).toBe('dismissed');
    expect(d.body.jobID).toBe(r.body.jobID);
    const s = await call('GET', loc);
    expect(s.body.status).toBe('dismissed');
    expectException(await call('GET', `${loc}/results`), 404, 'no-such-job');
    await sleep(300);
    expect(fs.existsSync(file('files/dismissed.json'))).toBe(false);
    // Dismissing again is harmless; unknown jobs are 404.
    expect((await call('DELETE', loc)).body.status).toBe('dismissed');
    expectException(await call('DELETE', '/jobs/00000000-0000-4000-8000-000000000000'), 404, 'no-such-job');
  });

  it('pauses and resumes a job', async () => {
    const r = await execute('slow', { 'write.path': 'files/paused.json' }, { Prefer: 'respond-async' });
    const loc = r.headers.location!;
    await until('progress', async () => (await call('GET', loc)).body.progress > 0);
    const p = await call('POST', `${loc}/pause`);
    expect(p.status, p.text).toBe(200);
    expect(p.body).toMatchObject({ status: 'running', message: 'paused', 'vantage:state': 'paused' });
    await sleep(1200); // progress is persisted every 500 ms
    const a = (await call('GET', loc)).body;
    await sleep(1200);
    const b = (await call('GET', loc)).body;
    expect(b['vantage:state']).toBe('paused');
    expect(b.progress).toBe(a.progress);
    expect(b.progress).toBeLessThan(100);
    expectException(await call('GET', `${loc}/results`), 404, 'result-not-ready');
    const q = await call('POST', `${loc}/resume`);
    expect(q.status).toBe(200);
    expect(q.body).toMatchObject({ status: 'running', 'vantage:state': 'running' });
    await until('the job to succeed', async () => (await call('GET', loc)).body.status === 'successful');
    expect(fs.existsSync(file('files/paused.json'))).toBe(true);
    // A finished job cannot be paused.
    expectException(await call('POST', `${loc}/pause`), 409, 'job-not-controllable');
    expectException(await call('GET', `${loc}/pause`), 405, 'method-not-allowed');
  });

  it('refuses bad executions with clear 4xx errors and stores nothing', async () => {
    const before = await jobCount();
    const good = { 'read.path': 'files/autzen.las', 'write.path': 'files/out.las' };
    const post = (body: string | Buffer, headers: Record<string, string> = { 'content-type': 'application/json' }) =>
      call('POST', '/processes/outliers/execution', { body, headers });

    expectException(await execute('nope', good), 404, 'no-such-process');

    let e = expectException(await execute('outliers', { ...good, 'read.colour': 'red' }), 400, 'invalid-input');
    expect(e.issues).toEqual([expect.objectContaining({ input: 'read.colour', message: expect.stringContaining('no input "read.colour"') })]);

    e = expectException(await execute('outliers', { ...good, 'outliers.k': 'eight' }), 400, 'invalid-input');
    expect(e.issues).toEqual([expect.objectContaining({ input: 'outliers.k' })]);
    e = expectException(await execute('outliers', { ...good, 'outliers.k': 0, 'outliers.method': 'magic' }), 400, 'invalid-input');
    expect(e.issues.map((i: any) => i.input).sort()).toEqual(['outliers.k', 'outliers.method']);
    e = expectException(await execute('outliers', { ...good, 'read.path': 42 }), 400, 'invalid-input');
    expect(e.issues[0].input).toBe('read.path');

    e = expectException(await execute('outliers', { 'write.path': 'files/out.las' }), 400, 'invalid-input');
    expect(e.issues).toEqual([expect.objectContaining({ input: 'read.path', message: expect.stringContaining('required') })]);

    e = expectException(await execute('outliers', { ...good, 'read.path': { href: 'http://example.com/a.las' } }), 400, 'invalid-input');
    expect(e.detail).toContain('href');

    expectException(await execute('outliers', { 'bad name': 1 }), 400, 'invalid-body');
    expectException(await post('{"inputs": {'), 400, 'invalid-body');
    expectException(await post('"just a string"'), 400, 'invalid-body');
    expectException(await post('[]'), 400, 'invalid-body');
    expectException(await post(JSON.stringify({ inputs: [] })), 400, 'invalid-body');
    e = expectException(await post(JSON.stringify({ inputs: good, subscriber: {} })), 400, 'invalid-body');
    expect(e.detail).toContain('subscriber');
    expectException(await post(JSON.stringify({ inputs: good, response: 'raw' })), 400, 'invalid-body');
    e = expectException(await post(JSON.stringify({ inputs: good, outputs: { nothing: {} } })), 400, 'invalid-input');
    expect(e.detail).toContain('no output "nothing"');
    expectException(await post(JSON.stringify({ inputs: good }), { 'content-type': 'text/plain' }), 415, 'unsupported-media-type');
    expectException(await post(`{"inputs":{"read.path":"${'x'.repeat(2 * 1024 * 1024)}"}}`), 413, 'payload-too-large');

    expect(await jobCount()).toBe(before);
  });

  it('restricts file inputs to the data roots', async () => {
    const before = await jobCount();
    fs.symlinkSync(lasSource, file('files/link.las'));
    fs.mkdirSync(path.join(tmp, 'outside'), { recursive: true });
    fs.symlinkSync(path.join(tmp, 'outside'), file('files/outdir'));
    const cases: [string, Record<string, unknown>][] = [
      ['absolute path outside', { 'read.path': lasSource, 'write.path': 'files/o.las' }],
      ['absolute write outside', { 'read.path': 'files/autzen.las', 'write.path': path.join(tmp, 'outside', 'o.las') }],
      ['traversal', { 'read.path': '../../../../../../etc/passwd', 'write.path': 'files/o.las' }],
      ['traversal through files/', { 'read.path': 'files/autzen.las', 'write.path': 'files/../../escaped.las' }],
      ['link to a file outside', { 'read.path': 'files/link.las', 'write.path': 'files/o.las' }],
      ['link to a folder outside', { 'read.path': 'files/autzen.las', 'write.path': 'files/outdir/o.las' }],
      ['store catalog', { 'read.path': 'files/autzen.las', 'write.path': 'catalog.sqlite' }],
      ['jobs database', { 'read.path': 'jobs.sqlite', 'write.path': 'files/o.las' }],
      ['datasets folder', { 'read.path': 'files/autzen.las', 'write.path': 'datasets/x.las' }],
      ['missing folder', { 'read.path': 'files/autzen.las', 'write.path': 'files/no/such/dir/o.las' }],
      ['a data folder itself', { 'read.path': 'files', 'write.path': 'files/o.las' }],
      ['the store folder itself', { 'read.path': 'files/autzen.las', 'write.path': '.' }],
      ['NUL byte', { 'read.path': 'files/autzen.las\0', 'write.path': 'files/o.las' }],
    ];
    for (const [what, inputs] of cases) {
      const e = expectException(await execute('copy', inputs), 400, 'invalid-input', Object.values(inputs).map(String));
      expect(e.issues.length, what).toBe(1);
      expect(['read.path', 'write.path'], what).toContain(e.issues[0].input);
    }
    expect(fs.existsSync(path.join(tmp, 'escaped.las'))).toBe(false);
    expect(fs.readdirSync(path.join(tmp, 'outside'))).toEqual([]);
    expect(await jobCount()).toBe(before);
    // Inside: relative to the store, or absolute within it.
    const ok = await execute('gen', { 'read.count': 10, 'write.path': file('files/abs.json') });
    expect(ok.status, ok.text).toBe(200);
  });

  it('lists jobs with limit/offset paging and filters', async () => {
    const all = (await call('GET', '/jobs?limit=1000')).body.jobs;
    expect(all.length).toBeGreaterThanOrEqual(6);
    for (const j of all) expect(j).toMatchObject({ type: 'process', jobID: expect.any(String), processID: expect.any(String), status: expect.any(String) });
    const p1 = (await call('GET', '/jobs?limit=2')).body;
    expect(p1.jobs.map((j: any) => j.jobID)).toEqual(all.slice(0, 2).map((j: any) => j.jobID));
    expect(p1.numberReturned).toBe(2);
    const next = p1.links.find((l: any) => l.rel === 'next');
    expect(next.href).toBe('/jobs?limit=2&offset=2');
    expect(p1.links.find((l: any) => l.rel === 'prev')).toBeUndefined();
    const p2 = (await call('GET', next.href)).body;
    expect(p2.jobs.map((j: any) => j.jobID)).toEqual(all.slice(2, 4).map((j: any) => j.jobID));
    expect(p2.links.find((l: any) => l.rel === 'prev').href).toBe('/jobs?limit=2&offset=0');
    const last = (await call('GET', `/jobs?limit=2&offset=${all.length - 1}`)).body;
    expect(last.jobs.length).toBe(1);
    expect(last.links.find((l: any) => l.rel === 'next')).toBeUndefined();
    const gen = (await call('GET', '/jobs?processID=gen&limit=1000')).body.jobs;
    expect(gen.length).toBe(all.filter((j: any) => j.processID === 'gen').length);
    expect(gen.every((j: any) => j.processID === 'gen')).toBe(true);
    const failed = (await call('GET', '/jobs?status=failed&limit=1000')).body.jobs;
    expect(failed.length).toBeGreaterThanOrEqual(1);
    expect(failed.every((j: any) => j.status === 'failed')).toBe(true);

    for (const q of ['limit=0', 'limit=abc', 'limit=1001', 'offset=-1', 'status=paused', 'processID=BAD%20ID', 'colour=red', 'limit=1&limit=2']) {
      expectException(await call('GET', `/jobs?${q}`), 400, 'invalid-parameter-value');
    }
    expectException(await call('GET', '/jobs/not-a-job'), 404, 'no-such-job');
    expectException(await call('GET', '/jobs/00000000-0000-4000-8000-000000000000'), 404, 'no-such-job');
    expectException(await call('GET', '/jobs/00000000-0000-4000-8000-000000000000/results'), 404, 'no-such-job');
    expectException(await call('GET', '/jobs/%E0%A4%A'), 400);
  });
});

describe('asynchronous by size or time', () => {
  let srv: Awaited<ReturnType<typeof start>>;
  beforeAll(async () => {
    srv = await start(makeStore('store-limits'), { syncLimitPoints: 1000, syncTimeoutMs: 1000 });
  });
  afterAll(async () => {
    await srv?.running.close();
  });

  it('answers 201 when the LAS input holds more than syncLimitPoints points', async () => {
    const r = await request(srv.port, 'POST', '/processes/copy/execution', { json: { inputs: { 'read.path': 'files/autzen.las', 'write.path': 'files/c.las' } } });
    expect(r.status, r.text).toBe(201);
    expect(r.headers['preference-applied']).toBe('respond-async');
    expect(r.body['vantage:async']).toBe('large-input');
    await until('the copy', async () => (await request(srv.port, 'GET', r.headers.location!)).body.status === 'successful');
  });

  it('answers 201 when a synchronous run takes longer than syncTimeoutMs', async () => {
    const r = await request(srv.port, 'POST', '/processes/slow/execution', { json: { inputs: { 'write.path': 'files/s.json' } } });
    expect(r.status, r.text).toBe(201);
    expect(r.body['vantage:async']).toBe('timeout');
    expect(r.headers.location).toBe(`/jobs/${r.body.jobID}`);
    await until('the slow job', async () => (await request(srv.port, 'GET', r.headers.location!)).body.status === 'successful');
    // Small and quick: still synchronous.
    const q = await request(srv.port, 'POST', '/processes/gen/execution', { json: { inputs: { 'read.count': 10, 'write.path': 'files/g.json' } } });
    expect(q.status, q.text).toBe(200);
  });
});

describe('restart', () => {
  it('resumes a job left running by a server that died', async () => {
    const storeDir = makeStore('store-restart');
    const a = await start(storeDir);
    const r = await request(a.port, 'POST', '/processes/slow/execution', {
      json: { inputs: { 'write.path': 'files/restart.json' } }, headers: { Prefer: 'respond-async' },
    });
    expect(r.status, r.text).toBe(201);
    const loc = r.headers.location!;
    await until('progress', async () => (await request(a.port, 'GET', loc)).body.progress > 0);
    // The process "dies": its job manager goes away without finishing the job.
    await a.server.jobs.close();
    await a.running.close();
    expect(fs.existsSync(path.join(storeDir, 'files/restart.json'))).toBe(false);

    const log = vi.spyOn(console, 'error').mockImplementation(() => undefined);
    const b = await start(storeDir);
    try {
      expect(log.mock.calls.map((c) => String(c[0])).join('\n')).toContain(`resumed 1 interrupted job(s): ${r.body.jobID}`);
    } finally {
      log.mockRestore();
    }
    try {
      const done = await until('the resumed job', async () => {
        const s = (await request(b.port, 'GET', loc)).body;
        expect(['running', 'successful']).toContain(s.status);
        return s.status === 'successful' && s;
      });
      expect(done['vantage:attempts']).toBe(2);
      const res = await request(b.port, 'GET', `${loc}/results`);
      expect(res.body.outputs.write.points).toBe(2000);
      expect(JSON.parse(fs.readFileSync(path.join(storeDir, 'files/restart.json'), 'utf8')).points).toBe(2000);
    } finally {
      await b.running.close();
    }
  });
});

afterAll(() => {
  fs.rmSync(tmp, { recursive: true, force: true });
});
