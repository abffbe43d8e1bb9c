/** Test / bench fixture: build the viewer when stale, make a store from a generated scene, start the real server. */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';
import { Store } from '@vantage/store';
import { decodeNode } from '@vantage/codec';

export const REPO = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../..');
export const WEB = path.join(REPO, 'apps/web');
export const DIST = path.join(WEB, 'dist');
const CLI = path.join(REPO, 'apps/cli/bin/vantage.js');

function newestMtime(p: string): number {
  const st = fs.statSync(p);
  if (!st.isDirectory()) return st.mtimeMs;
  let m = st.mtimeMs;
  for (const e of fs.readdirSync(p)) if (e !== 'dist' && e !== 'node_modules') m = Math.max(m, newestMtime(path.join(p, e)));
  return m;
}

/** `vite build apps/web` unless dist/index.html is newer than every source of the viewer (and the packages it bundles). */
export function buildWebIfStale(): void {
  const index = path.join(DIST, 'index.html');
  // The web app's own sources and the framework-free packages its pages import (payload format, styles, projections).
  const src = Math.max(newestMtime(WEB), ...['codec', 'styles', 'panorama'].map((p) => newestMtime(path.join(REPO, 'packages', p, 'src'))));
  if (fs.existsSync(index) && fs.statSync(index).mtimeMs >= src) return;
  execFileSync(path.join(REPO, 'node_modules/.bin/vite'), ['build', WEB, '--logLevel', 'warn'], { cwd: REPO, stdio: 'inherit' });
}

export function vantage(args: string[]): string {
  return execFileSync(process.execPath, [CLI, ...args], { cwd: REPO, encoding: 'utf8', maxBuffer: 64 << 20 });
}

/** Generate a scene (unless the file exists) and ingest it into `storeDir` (unless it already holds a dataset). */
export function makeStore(opts: { points: string; scene: string; storeDir: string }): void {
  if (!fs.existsSync(opts.scene)) vantage(['generate', '--points', opts.points, '--out', opts.scene]);
  if (fs.existsSync(path.join(opts.storeDir, 'catalog.sqlite'))) {
    const s = Store.open(opts.storeDir, { create: false });
    const ids = s.listDatasets().map((d) => d.id); s.close();
    for (const id of ids) vantage(['access', id, '--store', opts.storeDir, '--public']);
    if (ids.length) return;
  }
  vantage(['ingest', opts.scene, '--into', opts.storeDir, '--public']);
}

type ServerOptions = import('../../apps/server/src/index.ts').ServerOptions;

/**
 * The real server over `storeDir`, serving the built viewer. `opts`: what a test sets up besides (a node
 * registry with a test-only node type, the pipeline folders its plans are in, a small upload quota).
 */
export async function startServer(storeDir: string, opts: Pick<ServerOptions, 'registry' | 'pipelineDirs' | 'quotaBytes'> = {}): Promise<{ url: string; close(): Promise<void>; access: import('@vantage/access').AccessControl }> {
  const { createServer } = await import('../../apps/server/src/index.ts');
  const vs = createServer({ storeDir, webRoot: DIST, ...opts });
  const running = await vs.listen(0, '127.0.0.1');
  return { url: running.url, close: running.close, access: vs.access };
}

/** A building of the dataset (class 6): roof points of one cluster, read straight from the store. */
export function findBuilding(storeDir: string): { centre: [number, number, number]; roof: [number, number, number][]; depth: number } {
  const store = Store.open(storeDir, { create: false });
  try {
    const ds = store.listDatasets()[0];
    const [sx, sy, sz] = ds.scale, [ox, oy, oz] = ds.offset;
    const pts: [number, number, number][] = [];
    for (const node of store.nodes(ds.id).filter((n) => n.level <= 2)) {
      const buf = store.readNodePayload(ds.id, node);
      const p = decodeNode(new Uint8Array(zlib.brotliDecompressSync(buf)));
      const cls = p.attributes.classification as Uint8Array;
      for (let i = 0; i < p.count; i++) if (cls[i] === 6) pts.push([p.X[i] * sx + ox, p.Y[i] * sy + oy, p.Z[i] * sz + oz]);
    }
    if (!pts.length) throw new Error('no building points in the store');
    // A building where the tree is deepest (so flying close must refine beyond any overview), nearest
    // the data centre among those: the cluster of class-6 points within 6 m of the seed.
    const all = store.nodes(ds.id);
    const localDepth = (q: [number, number, number]): number => Math.max(0, ...all
      .filter((n) => n.numPoints > 0 && q[0] >= n.min[0] && q[0] <= n.max[0] && q[1] >= n.min[1] && q[1] <= n.max[1])
      .map((n) => n.level));
    const depths = pts.map(localDepth);
    const deepest = Math.max(...depths);
    const cx = (ds.min[0] + ds.max[0]) / 2, cy = (ds.min[1] + ds.max[1]) / 2;
    const seed = pts.filter((_, i) => depths[i] === deepest)
      .reduce((a, b) => (Math.hypot(b[0] - cx, b[1] - cy) < Math.hypot(a[0] - cx, a[1] - cy) ? b : a));
    const roof = pts.filter((q) => Math.hypot(q[0] - seed[0], q[1] - seed[1]) < 6);
    const centre: [number, number, number] = [0, 1, 2].map((k) => roof.reduce((s, q) => s + q[k], 0) / roof.length) as [number, number, number];
    centre[2] = Math.max(...roof.map((q) => q[2]));
    return { centre, roof, depth: deepest };
  } finally { store.close(); }
}

/**
 * A JSON request to the test server as a token's user (node:http, no keep-alive: the server closes between
 * tests). The body is parsed as JSON when it is JSON, else kept as text.
 */
export function apiRequest(baseUrl: string, bearer: string, method: string, p: string, json?: unknown): Promise<{ status: number; body: any }> {
  const payload = json === undefined ? undefined : Buffer.from(JSON.stringify(json));
  const u = new URL(baseUrl);
  return new Promise((resolve, reject) => {
    const req = http.request({ host: u.hostname, port: u.port, path: p, method, agent: false, headers: {
      authorization: `Bearer ${bearer}`, ...(payload ? { 'content-type': 'application/json', 'content-length': String(payload.length) } : {}),
    } }, (res) => {
      const c: Buffer[] = [];
      res.on('data', (d: Buffer) => c.push(d));
      res.on('end', () => { const t = Buffer.concat(c).toString(); let body: any = null; try { body = JSON.parse(t); } catch { body = t; } resolve({ status: res.statusCode!, body }); });
    });
    req.on('error', reject);
    req.end(payload);
  });
}
