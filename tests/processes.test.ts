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
import { ingest } from '@vantage/lod';
import { builtinRegistry, defineNode, fileOption, type NodeRegistry, type PointPackage } from '@vantage/pipeline';
import { ProcessCatalog } from '@vantage/processes';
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
  options: z.object({ path: fileOption('output', z.string().min(1).describe('output JSON file')) }).strict(),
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
  'dataset-points': {
    name: 'Dataset points', description: 'test: reads a stored dataset, writes a JSON summary',
    nodes: [{ id: 'read', type: 'readers.dataset', options: { store: '/set-by-the-server', dataset: 'autzen' } }, { id: 'write', type: 'writers.json' }],
    connections: chain('read', 'write'),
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

/** The test user of `start`: its relative file inputs resolve in <store>/files/tester. */
const USER = 'tester';

/** An empty store whose test user's folder (files/tester) holds a copy of autzen_trim.las. */
function makeStore(name: string): string {
  const dir = path.join(tmp, name);
  Store.open(dir, { create: true }).close();
  fs.mkdirSync(path.join(dir, 'files', USER), { recursive: true });
  fs.copyFileSync(lasSource, path.join(dir, 'files', USER, 'autzen.las'));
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
  const u = (await users.byName(USER)) ?? await users.create({ username: USER, password: 'a long test password', role: 'user' });
  tokens.set(running.port, (await users.createToken(u.id, 'processes test')).token);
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
  /** A file of the test user's folder, where its relative inputs resolve. */
  const file = (rel: string) => path.join(storeDir, 'files', USER, rel);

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
    const common = 'http://www.opengis.net/spec/ogcapi-common-1/1.0/conf/';
    const processes = 'http://www.opengis.net/spec/ogcapi-processes-1/1.0/conf/';
    expect([...r.body.conformsTo].sort()).toEqual([
      ...['core', 'landing-page', 'json', 'oas30'].map((c) => common + c),
      ...['core', 'ogc-process-description', 'json', 'oas30', 'job-list', 'dismiss'].map((c) => processes + c),
    ].sort());
  });

  it('serves the OGC API landing page on / to API clients, the viewer to browsers', async () => {
    const rel = 'http://www.opengis.net/def/rel/ogc/1.0/';
    for (const [what, headers, q] of [['Accept: application/json', { accept: 'application/json' }, ''], ['?f=json', { accept: 'text/html' }, '?f=json'], ['Accept: */*', { accept: '*/*' }, ''], ['no Accept', {}, '']] as const) {
      const r = await call('GET', `/${q}`, { headers });
      expect(r.status, what).toBe(200);
      expect(r.headers['content-type'], what).toMatch(/^application\/json/);
      expect(r.headers.vary, what).toMatch(/Accept/i);
      expect(r.body.title, what).toBe('Vantage');
      expect(typeof r.body.description).toBe('string');
      // Absolute: clients start here, and OWSLib fetches the service-desc href as it is.
      const link = (relation: string) => r.body.links.find((l: any) => l.rel === relation);
      const origin = `http://127.0.0.1:${srv.port}`;
      expect(link('self')).toMatchObject({ href: `${origin}/`, type: 'application/json' });
      expect(link('service-desc')).toMatchObject({ href: `${origin}/openapi`, type: 'application/vnd.oai.openapi+json;version=3.0' });
      expect(link('service-doc')).toMatchObject({ href: `${origin}/openapi?f=html`, type: 'text/html' });
      expect(link(`${rel}conformance`)).toMatchObject({ href: `${origin}/conformance`, type: 'application/json' });
      expect(link(`${rel}processes`)).toMatchObject({ href: `${origin}/processes`, type: 'application/json' });
      expect(link(`${rel}job-list`)).toMatchObject({ href: `${origin}/jobs`, type: 'application/json' });
      // The REST API's own definition (OpenAPI 3.1) is linked too.
      expect(r.body.links).toContainEqual(expect.objectContaining({ rel: 'service-desc', href: `${origin}/api/openapi.json`, type: 'application/vnd.oai.openapi+json;version=3.1' }));
    }
    // A browser (Accept: text/html first) and ?f=html keep the viewer's page.
    for (const [headers, q] of [[{ accept: 'text/html,application/xhtml+xml,application/xml;q=0.9,*/*;q=0.8' }, ''], [{ accept: 'application/json' }, '?f=html']] as const) {
      const r = await call('GET', `/${q}`, { headers });
      expect(r.status).toBe(200);
      expect(r.headers['content-type']).toMatch(/^text\/html/);
      expect(r.headers.vary).toMatch(/Accept/i);
      expect(r.text).toContain('<h1>Vantage</h1>');
    }
    expectException(await call('GET', '/?f=xml'), 400, 'invalid-parameter-value');
  });

  it('serves an OpenAPI 3.0 document of the OGC API (service-desc) and its HTML page (service-doc)', async () => {
    const r = await call('GET', '/openapi');
    expect(r.status).toBe(200);
    expect(r.headers['content-type']).toMatch(/^application\/vnd\.oai\.openapi\+json;\s*version=3\.0/);
    expect(r.body.openapi).toMatch(/^3\.0\.\d$/);
    const paths = r.body.paths;
    for (const [p, methods] of Object.entries({
      '/': ['get'], '/conformance': ['get'], '/processes': ['get'], '/processes/{processId}': ['get'],
      '/processes/{processId}/execution': ['post'], '/jobs': ['get'], '/jobs/{jobId}': ['get', 'delete'], '/jobs/{jobId}/results': ['get'],
    })) {
      for (const m of methods) expect(paths[p]?.[m], `${m} ${p}`).toMatchObject({ summary: expect.any(String), responses: expect.any(Object) });
    }
    // 3.0, not 3.1: no "type" arrays or "const" (zod's 3.1 output) anywhere in the schemas.
    expect(r.text).not.toMatch(/"type":\[|"const":/);
    expect(paths['/jobs'].get.parameters.map((x: any) => x.name)).toEqual(expect.arrayContaining(['limit', 'offset', 'processID', 'status']));
    expect(paths['/processes/{processId}/execution'].post.responses).toMatchObject({ 200: expect.any(Object), 201: expect.any(Object), 429: expect.any(Object), 413: expect.any(Object) });
    const doc = await call('GET', '/openapi?f=html');
    expect(doc.status).toBe(200);
    expect(doc.headers['content-type']).toMatch(/^text\/html/);
    expect(doc.text).toContain('/processes/{processId}/execution');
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
    // read and write have twins (a stored dataset, a layer: tests/classify-pipeline.test.ts): a file path is
    // one of two ways to run, so not required as such; leaving both out is refused when the plan is checked.
    expect(d.inputs['read.path']).toMatchObject({ minOccurs: 0, maxOccurs: 1, schema: { type: 'string' } });
    expect(d.inputs['write.path']).toMatchObject({ minOccurs: 0, schema: { type: 'string' } });
    expect(d.inputs['outliers.k']).toMatchObject({ minOccurs: 0, schema: { type: 'integer', default: 8 } });
    expect(d.inputs['outliers.method'].schema.enum).toEqual(['statistical', 'radius']);
    // Each input names its node and the node type it is an option of: a form shows one twin's options, not both.
    expect(d.inputs['read.path']).toMatchObject({ 'vantage:node': 'read', 'vantage:nodeType': 'readers.las' });
    expect(d.inputs['read.dataset']).toMatchObject({ 'vantage:node': 'read', 'vantage:nodeType': 'readers.dataset' });
    expect(d.inputs['write.layer']).toMatchObject({ 'vantage:node': 'write', 'vantage:nodeType': 'writers.attributes' });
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
    const r = await execute('gen', { 'read.count': 500, 'write.path': 'gen.json' });
    expect(r.status, r.text).toBe(200);
    expect(r.body.status).toBe('successful');
    expect(r.body.processID).toBe('gen');
    expect(r.body.jobID).toMatch(/^[0-9a-f-]{36}$/);
    expect(r.body.outputs.write).toEqual({ path: file('gen.json'), points: 500 });
    expect(r.body.outputs.read).toEqual({ points: 500 });
    expect(r.body.outputs.summary.nodes.map((n: any) => n.id)).toEqual(['read', 'write']);
    expect(r.headers['content-location']).toBe(`/jobs/${r.body.jobID}/results`);
    expect(JSON.parse(fs.readFileSync(file('gen.json'), 'utf8'))).toEqual({ points: 500, sumX: (499 * 500) / 2 });
    expect(await jobCount()).toBe(before + 1);
    const j = await call('GET', `/jobs/${r.body.jobID}`);
    expect(j.body).toMatchObject({ jobID: r.body.jobID, processID: 'gen', type: 'process', status: 'successful', progress: 100 });
    // Qualified input values ({ "value": … }) work too.
    const q = await execute('gen', { 'read.count': { value: 3 }, 'write.path': { value: 'gen3.json', mediaType: 'text/plain' } });
    expect(q.status, q.text).toBe(200);
    expect(q.body.outputs.write.points).toBe(3);
  });

  it('executes a real LAS copy synchronously (readers.las → writers.las)', async () => {
    const r = await execute('copy', { 'read.path': 'autzen.las', 'write.path': 'copy.las' });
    expect(r.status, r.text).toBe(200);
    const h = await readHeader(lasSource);
    expect(r.body.outputs.write.points).toBe(h.pointCount);
    expect((await readHeader(file('copy.las'))).pointCount).toBe(h.pointCount);
  });

  it.skipIf(!!kernelsMissing)(`runs pipelines/outliers.json on autzen_trim.las${kernelsMissing ? ` (skipped: ${kernelsMissing})` : ''}`, async () => {
    const r = await execute('outliers', { 'read.path': 'autzen.las', 'write.path': 'autzen-sor.las', 'outliers.k': 8 });
    expect(r.status, r.text).toBe(200);
    const h = await readHeader(lasSource);
    expect(r.body.outputs.write.points).toBe(h.pointCount);
    expect(r.body.outputs.outliers.outliers).toBeGreaterThan(0);
    expect(r.body.outputs.outliers.outliers).toBeLessThan(h.pointCount / 10);
    expect((await readHeader(file('autzen-sor.las'))).pointCount).toBe(h.pointCount);
  });

  it('answers a failed synchronous job with 500 and the job\'s message', async () => {
    const r = await execute('fails', { 'write.path': 'never.json' });
    const e = expectException(r, 500, 'job-failed');
    expect(e.detail).toContain('the test node failed on purpose');
    expect(e.jobID).toMatch(/^[0-9a-f-]{36}$/);
    expect(fs.existsSync(file('never.json'))).toBe(false);
    expect((await call('GET', `/jobs/${e.jobID}`)).body.status).toBe('failed');
    const res = expectException(await call('GET', `/jobs/${e.jobID}/results`), 500, 'job-failed');
    expect(res.detail).toContain('the test node failed on purpose');
    // Messages naming files show them relative to the user's folder.
    const m = expectException(await execute('copy', { 'read.path': 'missing.las', 'write.path': 'm.las' }), 500, 'job-failed');
    expect(m.detail).toMatch(/(^|[\s"'])missing\.las/);
    expect((await call('GET', `/jobs/${m.jobID}`)).text).not.toContain(tmp);
  });

  it('executes asynchronously with Prefer: respond-async: 201 + Location, status, results', async () => {
    const r = await execute('slow', { 'write.path': 'slow.json' }, { Prefer: 'respond-async' });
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
    expect(res.body.outputs.write).toEqual({ path: file('slow.json'), points: 2000 });
    expect(fs.existsSync(file('slow.json'))).toBe(true);
  });

  it('dismisses a running job (DELETE): status dismissed, no output', async () => {
    const r = await execute('slow', { 'read.count': 5000, 'write.path': 'dismissed.json' }, { Prefer: 'respond-async' });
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
    expect(fs.existsSync(file('dismissed.json'))).toBe(false);
    // Dismissing again is harmless; unknown jobs are 404.
    expect((await call('DELETE', loc)).body.status).toBe('dismissed');
    expectException(await call('DELETE', '/jobs/00000000-0000-4000-8000-000000000000'), 404, 'no-such-job');
  });

  it('pauses and resumes a job', async () => {
    const r = await execute('slow', { 'write.path': 'paused.json' }, { Prefer: 'respond-async' });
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
    expect(fs.existsSync(file('paused.json'))).toBe(true);
    // A finished job cannot be paused.
    expectException(await call('POST', `${loc}/pause`), 409, 'job-not-controllable');
    expectException(await call('GET', `${loc}/pause`), 405, 'method-not-allowed');
  });

  it('refuses bad executions with clear 4xx errors and stores nothing', async () => {
    const before = await jobCount();
    const good = { 'read.path': 'autzen.las', 'write.path': 'out.las' };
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

    e = expectException(await execute('outliers', { 'write.path': 'out.las' }), 400, 'invalid-input');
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

  it('restricts file inputs to the user\'s folder, never the store\'s own files', async () => {
    const before = await jobCount();
    const store = (rel: string) => path.join(storeDir, rel);
    fs.symlinkSync(lasSource, file('link.las'));
    fs.mkdirSync(path.join(tmp, 'outside'), { recursive: true });
    fs.symlinkSync(path.join(tmp, 'outside'), file('outdir'));
    const cases: [string, Record<string, unknown>, RegExp][] = [
      ['absolute path outside', { 'read.path': lasSource, 'write.path': 'o.las' }, /outside your folder/],
      ['absolute write outside', { 'read.path': 'autzen.las', 'write.path': path.join(tmp, 'outside', 'o.las') }, /outside your folder/],
      ['traversal', { 'read.path': '../../../../../../etc/passwd', 'write.path': 'o.las' }, /outside your folder/],
      ['traversal out of the folder', { 'read.path': 'autzen.las', 'write.path': '../../../escaped.las' }, /outside your folder/],
      ['link to a file outside', { 'read.path': 'link.las', 'write.path': 'o.las' }, /outside your folder/],
      ['link to a folder outside', { 'read.path': 'autzen.las', 'write.path': 'outdir/o.las' }, /outside your folder/],
      ['store catalog', { 'read.path': 'autzen.las', 'write.path': store('catalog.sqlite') }, /inside the store folder/],
      ['store catalog, relative', { 'read.path': 'autzen.las', 'write.path': '../../catalog.sqlite' }, /inside the store folder/],
      ['jobs database', { 'read.path': store('jobs.sqlite'), 'write.path': 'o.las' }, /inside the store folder/],
      ['access database', { 'read.path': store('access.sqlite'), 'write.path': 'o.las' }, /inside the store folder/],
      ['datasets folder', { 'read.path': 'autzen.las', 'write.path': store('datasets/x.las') }, /inside the store folder/],
      ['a LAS file in the store folder', { 'read.path': 'autzen.las', 'write.path': store('x.las') }, /inside the store folder/],
      ['missing folder', { 'read.path': 'autzen.las', 'write.path': 'no/such/dir/o.las' }, /does not exist/],
      ['the user folder itself', { 'read.path': '.', 'write.path': 'o.las' }, /a folder, not a file/],
      ['NUL byte', { 'read.path': 'autzen.las\0', 'write.path': 'o.las' }, /1 to 4096 characters/],
    ];
    for (const [what, inputs, message] of cases) {
      const e = expectException(await execute('copy', inputs), 400, 'invalid-input', Object.values(inputs).map(String));
      expect(e.issues.length, what).toBe(1);
      expect(['read.path', 'write.path'], what).toContain(e.issues[0].input);
      expect(e.issues[0].message, what).toMatch(message);
      expect(e.issues[0].message, what).toContain(`"${e.issues[0].input}"`); // names the option
    }
    expect(fs.existsSync(path.join(tmp, 'escaped.las'))).toBe(false);
    expect(fs.existsSync(store('x.las'))).toBe(false);
    expect(fs.readdirSync(path.join(tmp, 'outside'))).toEqual([]);
    expect(await jobCount()).toBe(before);
    // Inside: relative to the user's folder, or absolute within it.
    const ok = await execute('gen', { 'read.count': 10, 'write.path': file('abs.json') });
    expect(ok.status, ok.text).toBe(200);
    expect(ok.body.outputs.write.path).toBe(file('abs.json'));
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
    const r = await request(srv.port, 'POST', '/processes/copy/execution', { json: { inputs: { 'read.path': 'autzen.las', 'write.path': 'c.las' } } });
    expect(r.status, r.text).toBe(201);
    expect(r.headers['preference-applied']).toBe('respond-async');
    expect(r.body['vantage:async']).toBe('large-input');
    await until('the copy', async () => (await request(srv.port, 'GET', r.headers.location!)).body.status === 'successful');
  });

  it('asks every reader how many points it will read: a generated or stored-dataset input counts too', async () => {
    const gen = await request(srv.port, 'POST', '/processes/gen/execution', { json: { inputs: { 'read.count': 5000, 'write.path': 'g5000.json' } } });
    expect(gen.status, gen.text).toBe(201);
    expect(gen.body['vantage:async']).toBe('large-input');
    // readers.dataset: a stored dataset of 110 000 points.
    await ingest(srv.server.store.root, [lasSource], { id: 'autzen', workers: 1 });
    await srv.server.access.datasets.set('autzen', { public: true });
    const r = await request(srv.port, 'POST', '/processes/dataset-points/execution', { json: { inputs: { 'write.path': 'd.json' } } });
    expect(r.status, r.text).toBe(201);
    expect(r.body['vantage:async']).toBe('large-input');
    const done = await until('the dataset job', async () => { const s = (await request(srv.port, 'GET', r.headers.location!)).body; return s.status !== 'running' && s.status !== 'accepted' && s; });
    expect(done.status, JSON.stringify(done)).toBe('successful');
    const res = await request(srv.port, 'GET', `${r.headers.location}/results`);
    expect(res.body.outputs.write.points).toBe((await readHeader(lasSource)).pointCount);
  });

  it('answers 201 when a synchronous run takes longer than syncTimeoutMs', async () => {
    // 500 points (under the limit) in 5 packages of 400 ms each.
    const r = await request(srv.port, 'POST', '/processes/slow/execution', { json: { inputs: { 'read.count': 500, 'slow.delayMs': 400, 'write.path': 's.json' } } });
    expect(r.status, r.text).toBe(201);
    expect(r.body['vantage:async']).toBe('timeout');
    expect(r.headers.location).toBe(`/jobs/${r.body.jobID}`);
    await until('the slow job', async () => (await request(srv.port, 'GET', r.headers.location!)).body.status === 'successful');
    // Small and quick: still synchronous.
    const q = await request(srv.port, 'POST', '/processes/gen/execution', { json: { inputs: { 'read.count': 10, 'write.path': 'g.json' } } });
    expect(q.status, q.text).toBe(200);
  });
});

describe('per-user folders and quotas', () => {
  let storeDir: string;
  let srv: Awaited<ReturnType<typeof start>>;
  const token: Record<string, string> = {};
  const as = (who: string, method: string, p: string, opts: Parameters<typeof request>[3] = {}) =>
    request(srv.port, method, p, { ...opts, headers: { authorization: `Bearer ${token[who]}`, ...opts.headers } });
  const run = (who: string, id: string, inputs: Record<string, unknown>, headers: Record<string, string> = {}) =>
    as(who, 'POST', `/processes/${id}/execution`, { json: { inputs }, headers });
  const home = (who: string, rel = '') => path.join(storeDir, 'files', who, rel);
  /** Room for a few copies of autzen_trim.las (3.7 MB). */
  const QUOTA = 30_000_000;

  beforeAll(async () => {
    storeDir = makeStore('store-owners');
    srv = await start(storeDir, { maxJobsPerUser: 2, quotaBytes: QUOTA });
    const users = srv.server.access.users;
    for (const [name, role] of [['alice', 'user'], ['bob', 'user'], ['boss', 'admin']] as const) {
      const u = await users.create({ username: name, password: `${name} has a long password`, role });
      token[name] = (await users.createToken(u.id, 'quota test')).token;
    }
  });
  afterAll(async () => {
    await srv?.running.close();
  });

  it('gives each user a folder: relative paths resolve in it; other users\' files are out of reach', async () => {
    const a = await run('alice', 'gen', { 'read.count': 7, 'write.path': 'mine.json' });
    expect(a.status, a.text).toBe(200);
    expect(a.body.outputs.write.path).toBe(home('alice', 'mine.json'));
    const before = fs.readFileSync(home('alice', 'mine.json'), 'utf8');
    fs.copyFileSync(lasSource, home('alice', 'a.las'));
    // Bob can neither read nor overwrite Alice's files, relative or absolute; he does not learn whether they exist.
    const refused: Record<string, unknown>[] = [
      { 'read.path': '../alice/a.las', 'write.path': 'b.las' },
      { 'read.path': home('alice', 'a.las'), 'write.path': 'b.las' },
      { 'read.path': '../alice/no-such.las', 'write.path': 'b.las' },
      { 'read.path': '../alice/no/such/folder.las', 'write.path': 'b.las' },
    ];
    const messages: string[] = [];
    for (const inputs of refused) {
      const e = expectException(await run('bob', 'copy', inputs), 400, 'invalid-input', Object.values(inputs).map(String));
      expect(e.issues).toEqual([expect.objectContaining({ input: 'read.path', message: expect.stringMatching(/"read\.path".*outside your folder/) })]);
      messages.push(e.issues[0].message.replace(JSON.stringify(inputs['read.path']), 'X'));
    }
    expect(new Set(messages).size).toBe(1);
    fs.copyFileSync(lasSource, home('bob', 'b.las'));
    for (const target of ['../alice/mine.json', home('alice', 'mine.json')]) {
      const e = expectException(await run('bob', 'gen', { 'read.count': 1, 'write.path': target }), 400, 'invalid-input', [target]);
      expect(e.issues[0]).toMatchObject({ input: 'write.path', message: expect.stringContaining('outside your folder') });
    }
    expect(fs.readFileSync(home('alice', 'mine.json'), 'utf8')).toBe(before);
    // His own folder works.
    const b = await run('bob', 'copy', { 'read.path': 'b.las', 'write.path': 'copy.las' });
    expect(b.status, b.text).toBe(200);
    expect(fs.existsSync(home('bob', 'copy.las'))).toBe(true);
  });

  it('lets administrators address every user\'s files, never the store\'s own', async () => {
    fs.mkdirSync(home('alice'), { recursive: true });
    fs.copyFileSync(lasSource, home('alice', 'for-boss.las'));
    const r = await run('boss', 'copy', { 'read.path': '../alice/for-boss.las', 'write.path': home('bob', 'from-boss.las') });
    expect(r.status, r.text).toBe(200);
    expect((await readHeader(home('bob', 'from-boss.las'))).pointCount).toBe((await readHeader(lasSource)).pointCount);
    // Relative paths of an administrator resolve in their own folder too.
    const g = await run('boss', 'gen', { 'read.count': 2, 'write.path': 'own.json' });
    expect(g.status, g.text).toBe(200);
    expect(g.body.outputs.write.path).toBe(home('boss', 'own.json'));
    for (const target of [path.join(storeDir, 'boss.las'), path.join(storeDir, 'datasets', 'x.las'), path.join(storeDir, 'catalog.sqlite'), '../../access.sqlite']) {
      const e = expectException(await run('boss', 'gen', { 'read.count': 1, 'write.path': target }), 400, 'invalid-input', [target]);
      expect(e.issues[0]).toMatchObject({ input: 'write.path', message: expect.stringMatching(/"write\.path".*inside the store folder/) });
    }
    expect(fs.existsSync(path.join(storeDir, 'boss.las'))).toBe(false);
  });

  it('limits the jobs a user runs at once (429), per user; administrators are not limited', async () => {
    const slow = (who: string, n: number) => run(who, 'slow', { 'write.path': `slow${n}.json`, 'slow.delayMs': 200 }, { Prefer: 'respond-async' });
    const started = [await slow('alice', 1), await slow('alice', 2)];
    for (const r of started) expect(r.status, r.text).toBe(201);
    const e = expectException(await slow('alice', 3), 429, 'too-many-jobs');
    expect(e.detail).toMatch(/2 jobs/);
    expect(e).toMatchObject({ limit: 2, running: 2 });
    // Other users and administrators still run.
    const b = await slow('bob', 1);
    expect(b.status, b.text).toBe(201);
    const boss = [await slow('boss', 1), await slow('boss', 2), await slow('boss', 3)];
    for (const r of boss) expect(r.status, r.text).toBe(201);
    // A finished (here: dismissed) job frees its place.
    expect((await as('alice', 'DELETE', started[0].headers.location!)).body.status).toBe('dismissed');
    const again = await slow('alice', 4);
    expect(again.status, again.text).toBe(201);
    for (const [who, r] of [['alice', started[1]], ['alice', again], ['bob', b], ...boss.map((x) => ['boss', x] as const)] as const) {
      await as(who, 'DELETE', r.headers.location!);
    }
  });

  it('refuses jobs of a user whose folder is over the disk quota (413); administrators are not limited', async () => {
    fs.mkdirSync(home('bob'), { recursive: true });
    fs.writeFileSync(home('bob', 'big.bin'), '');
    fs.truncateSync(home('bob', 'big.bin'), QUOTA + 1); // sparse: its size counts, no disk is used
    const e = expectException(await run('bob', 'gen', { 'read.count': 1, 'write.path': 'more.json' }), 413, 'disk-quota-exceeded');
    expect(e.detail).toMatch(/quota/);
    expect(e.quotaBytes).toBe(QUOTA);
    expect(e.usedBytes).toBeGreaterThan(QUOTA);
    expect(fs.existsSync(home('bob', 'more.json'))).toBe(false);
    // Others are not affected; an administrator may still write into Bob's folder.
    expect((await run('alice', 'gen', { 'read.count': 1, 'write.path': 'fine.json' })).status).toBe(200);
    expect((await run('boss', 'gen', { 'read.count': 1, 'write.path': home('bob', 'by-boss.json') })).status).toBe(200);
    // Freeing space lifts the refusal.
    fs.rmSync(home('bob', 'big.bin'));
    const ok = await run('bob', 'gen', { 'read.count': 1, 'write.path': 'more.json' });
    expect(ok.status, ok.text).toBe(200);
  });
});

describe('restart', () => {
  it('resumes a job left running by a server that died', async () => {
    const storeDir = makeStore('store-restart');
    const a = await start(storeDir);
    const r = await request(a.port, 'POST', '/processes/slow/execution', {
      json: { inputs: { 'write.path': 'restart.json' } }, headers: { Prefer: 'respond-async' },
    });
    expect(r.status, r.text).toBe(201);
    const loc = r.headers.location!;
    await until('progress', async () => (await request(a.port, 'GET', loc)).body.progress > 0);
    // The process "dies": its job manager goes away without finishing the job.
    await a.server.jobs.close();
    await a.running.close();
    expect(fs.existsSync(path.join(storeDir, 'files', USER, 'restart.json'))).toBe(false);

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
      expect(JSON.parse(fs.readFileSync(path.join(storeDir, 'files', USER, 'restart.json'), 'utf8')).points).toBe(2000);
    } finally {
      await b.running.close();
    }
  });
});

describe('the process catalog asks the node types', () => {
  it('file inputs are the options the node types mark as files, whatever they are called', () => {
    const catalog = new ProcessCatalog([plansDir], testRegistry());
    expect(catalog.fileInputs(catalog.get('copy')!)).toEqual({ 'read.path': 'input', 'write.path': 'output' });
    expect(catalog.fileInputs(catalog.get('gen')!)).toEqual({ 'write.path': 'output' });
    // readers.dataset's twin readers.las reads a file: a read.path input switches the node to it, so it is checked too.
    expect(catalog.fileInputs(catalog.get('dataset-points')!)).toEqual({ 'read.path': 'input', 'write.path': 'output' });
  });
});

afterAll(() => {
  fs.rmSync(tmp, { recursive: true, force: true });
});
