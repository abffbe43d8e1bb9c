/**
 * The plans of pipelines/ on files and on stored datasets (the twin switch, packages/pipeline plan.ts), through
 * the CLI and as OGC processes: a process written for files runs on a dataset the caller may see and edit,
 * and the server's store binding and rights checks apply to the switched nodes as to any dataset plan.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { decodeNode } from '@vantage/codec';
import { createPointWriter, openPointFile } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { builtinRegistry } from '@vantage/pipeline';
import { describeScene, generateScene } from '@vantage/scene';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { REPO_ROOT } from './data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-classify-'));
const storeDir = path.join(tmp, 'store');
const scene = path.join(tmp, 'scene.las');
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const POINTS = 60_000;
const registry = builtinRegistry();
/** classify.json runs once H1's and H2's nodes are registered (filters.ground, filters.hag, filters.objects). */
const classifyReady = ['filters.ground', 'filters.hag', 'filters.objects'].every((t) => registry.get(t));

let vs: VantageServer, srv: RunningServer;
const tokens: Record<string, string> = {};

interface Res { status: number; text: string; body: any }
function request(method: string, p: string, who: string, json?: unknown): Promise<Res> {
  const payload = json === undefined ? undefined : Buffer.from(JSON.stringify(json));
  const headers: Record<string, string> = { authorization: `Bearer ${tokens[who]}` };
  if (payload) { headers['content-type'] = 'application/json'; headers['content-length'] = String(payload.length); }
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const text = Buffer.concat(chunks).toString('utf8');
        let body: any = null;
        try { body = JSON.parse(text); } catch { /* not JSON */ }
        resolve({ status: res.statusCode!, text, body });
      });
    });
    req.on('error', reject);
    req.end(payload);
  });
}

function vantage(...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26, timeout: 300_000, killSignal: 'SIGKILL' });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

async function classesOf(file: string): Promise<Map<number, number>> {
  const counts = new Map<number, number>();
  const r = await openPointFile(file);
  for await (const c of r.chunks({ maxPoints: 100_000 })) for (const v of c.attributes.classification as Uint8Array) counts.set(v, (counts.get(v) ?? 0) + 1);
  await r.close();
  return counts;
}

beforeAll(async () => {
  const opts = { points: POINTS, seed: 5 };
  const sc = describeScene(opts);
  const w = await createPointWriter(scene, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  await ingest(storeDir, [scene], { id: 'site', maxLeafPoints: 10_000, workers: 1 });
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [path.join(REPO_ROOT, 'pipelines')], pipelineThreads: 2 });
  srv = await vs.listen(0, '127.0.0.1');
  const a = vs.access;
  for (const name of ['owner', 'viewer', 'stranger']) {
    const u = await a.users.create({ username: name, password: `${name} password 42`, role: 'user' });
    tokens[name] = (await a.users.createToken(u.id, 'test')).token;
    if (name === 'owner') await a.datasets.set('site', { owner: u.id, public: false });
    if (name === 'viewer') await a.datasets.grant('site', u.id, 'view', null);
  }
}, 180_000);

afterAll(async () => {
  await srv?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('a process written for files, on a stored dataset (twin switch over OGC)', () => {
  it('the description lists the twins\' options as inputs: a file or a dataset, neither required as such', async () => {
    const d = (await request('GET', '/processes/outliers', 'owner')).body;
    for (const k of ['read.path', 'read.dataset', 'read.store', 'read.bbox', 'write.path', 'write.layer', 'write.store']) expect(d.inputs[k], k).toMatchObject({ minOccurs: 0 });
    expect(d.inputs['read.dataset'].description).toContain('readers.dataset instead of readers.las');
    expect(d.inputs['outliers.k'].schema.default).toBe(8);
  });

  it('runs on the dataset and stores the layer; rights apply as to any dataset plan (stranger 404, viewer 403)', async () => {
    const inputs = { 'read.dataset': 'site', 'write.layer': 'sor' };
    const stranger = await request('POST', '/processes/outliers/execution', 'stranger', { inputs });
    expect(stranger.status, stranger.text).toBe(404);
    expect(stranger.body.detail).toBe('no dataset "site"');
    const viewer = await request('POST', '/processes/outliers/execution', 'viewer', { inputs });
    expect(viewer.status, viewer.text).toBe(403);
    expect(vs.store.getLayer('site', 'sor')).toBeFalsy();
    // read.store / write.store need not be given: the server binds them to its own store, whatever they say.
    const r = await request('POST', '/processes/outliers/execution', 'owner', { inputs: { ...inputs, 'read.store': '/somewhere/else', 'write.store': '/elsewhere' } });
    expect(r.status, r.text).toBe(200);
    expect(r.body.outputs.write).toMatchObject({ layer: 'sor', points: POINTS });
    const layer = vs.store.getLayer('site', 'sor')!;
    expect(layer.attributes.map((x) => x.name)).toEqual(['classification']);
  }, 120_000);

  it('file and dataset options at once are refused naming both; a dataset plan\'s file path is checked as a file input', async () => {
    const both = await request('POST', '/processes/outliers/execution', 'owner', { inputs: { 'read.path': 'x.las', 'read.dataset': 'site', 'write.layer': 'sor' } });
    expect(both.status, both.text).toBe(400);
    expect(both.body.detail).toContain('read.path (readers.las) and read.dataset (readers.dataset) are options of two different node types');
    const outside = await request('POST', '/processes/outliers/execution', 'owner', { inputs: { 'read.path': '/etc/passwd', 'write.layer': 'sor' } });
    expect(outside.status, outside.text).toBe(400);
    expect(outside.body.detail).toContain('outside');
    const neither = await request('POST', '/processes/outliers/execution', 'owner', { inputs: { 'write.layer': 'sor' } });
    expect(neither.status, neither.text).toBe(400);
    expect(neither.body.issues).toEqual([expect.objectContaining({ input: 'read.path', message: expect.stringContaining('required') })]);
  });
});

describe.skipIf(!classifyReady)('pipelines/classify.json', () => {
  it('through the CLI on a file: every point written with its new class and HeightAboveGround as extra bytes', async () => {
    const out = path.join(tmp, 'classified.las');
    const r = vantage('run', 'pipelines/classify.json', '--set', `read.path=${scene}`, '--set', `write.path=${out}`, '--json');
    expect(r.code, r.stderr).toBe(0);
    const summary = JSON.parse(r.stdout);
    expect(summary.nodes.map((n: any) => n.id)).toEqual(['read', 'outliers', 'ground', 'hag', 'objects', 'write']);
    const f = await openPointFile(out);
    expect(f.header.pointCount).toBe(POINTS);
    expect(f.header.extraBytes.map((d) => d.name)).toContain('HeightAboveGround');
    await f.close();
    const classes = await classesOf(out);
    // Ground, building and high vegetation are all found in a scene that has them.
    for (const c of [2, 6, 5]) expect(classes.get(c) ?? 0, `class ${c}`).toBeGreaterThan(POINTS / 100);
  }, 300_000);

  it('as an OGC process on the stored dataset: layer "classes" with classification and HeightAboveGround', async () => {
    const r = await request('POST', '/processes/classify/execution', 'owner', { inputs: { 'read.dataset': 'site', 'write.layer': 'classes' } });
    expect(r.status, r.text).toBe(200);
    const layer = vs.store.getLayer('site', 'classes')!;
    expect(layer.attributes.map((x) => x.name)).toEqual(expect.arrayContaining(['classification', 'HeightAboveGround']));
    const cls = layer.attributes.find((x) => x.name === 'classification')!;
    expect(cls.min).toBeLessThanOrEqual(2);
    expect(cls.max).toBeGreaterThanOrEqual(6);
    const viewer = await request('POST', '/processes/classify/execution', 'viewer', { inputs: { 'read.dataset': 'site', 'write.layer': 'classes2' } });
    expect(viewer.status).toBe(403);
    // The same classes as the file run, point for point (the dataset streams its points in node order, the file
    // in file order: the analyses must not depend on it).
    const byPos = new Map<string, number>();
    const f = await openPointFile(path.join(tmp, 'classified.las'));
    for await (const c of f.chunks({ maxPoints: 100_000 })) for (let i = 0; i < c.count; i++) byPos.set(`${c.X[i]},${c.Y[i]},${c.Z[i]}`, Number(c.attributes.classification[i]));
    await f.close();
    let same = 0, compared = 0;
    for (const n of vs.store.nodes('site')) {
      if (!n.numPoints) continue;
      const pts = decodeNode(new Uint8Array(zlib.brotliDecompressSync(vs.store.readNodePayload('site', n))));
      const cls = vs.store.layerNode('site', 'classes', n.key)!.attributes.classification!;
      for (let i = 0; i < pts.count; i++, compared++) if (cls[i] === byPos.get(`${pts.X[i]},${pts.Y[i]},${pts.Z[i]}`)) same++;
    }
    expect(compared).toBe(POINTS);
    expect(same).toBe(POINTS);
  }, 300_000);
});
