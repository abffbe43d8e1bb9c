/**
 * npm run bench:tiles — node payload serving: the Vantage server against nginx serving the same bytes as files.
 *
 * Builds (or reuses, under .tmp/bench) a store from a generated scene (BENCH_POINTS, default 3M), exports every
 * node payload (the stored brotli bytes) as a file under the same URL path the API uses, starts nginx on a
 * loopback port (sendfile on, gzip off, `add_header Content-Encoding br`, 2 workers, pid/logs/temp in a temp
 * prefix) and `vantage serve` in a child process, then drives each with autocannon: the same random sequence of
 * node URLs, Accept-Encoding: br, BENCH_CONNECTIONS (50) connections for BENCH_SECONDS (10) s after a 2 s warm-up.
 * Prints requests/s, p50/p99 latency and MB/s of both, and the ratio (target: Vantage >= 0.5 x nginx).
 * Everything runs on the same machine: autocannon, nginx and the server share its CPUs.
 */
import { execFileSync, spawn, spawnSync, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import net from 'node:net';
import os from 'node:os';
import path from 'node:path';
import { Store } from '@vantage/store';
import { REPO_ROOT } from '../data.ts';
import { describePayloads, driveUrls, nodeUrls } from './node-urls.ts';


const dir = path.join(REPO_ROOT, '.tmp', 'bench');
fs.mkdirSync(dir, { recursive: true });
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const points = process.env.BENCH_POINTS ?? '3M';
const connections = Number(process.env.BENCH_CONNECTIONS ?? 50);
const seconds = Number(process.env.BENCH_SECONDS ?? 10);
const NGINX = '/usr/sbin/nginx';

function run(args: string[]): any {
  const out = execFileSync(process.execPath, [cli, ...args, '--json'], { encoding: 'utf8', maxBuffer: 1 << 26, stdio: ['ignore', 'pipe', 'inherit'] });
  return JSON.parse(out);
}

function ensureNginx(): void {
  if (fs.existsSync(NGINX)) return;
  console.error('nginx missing: apt-get install -y nginx-light');
  const sudo = process.getuid?.() === 0 ? [] : ['sudo'];
  const env = { ...process.env, DEBIAN_FRONTEND: 'noninteractive' };
  for (const args of [['apt-get', 'update', '-qq'], ['apt-get', 'install', '-y', '-qq', '--no-install-recommends', 'nginx-light']]) {
    const r = spawnSync(sudo[0] ?? args[0], sudo.length ? args : args.slice(1), { stdio: 'inherit', env });
    if (r.status !== 0) throw new Error(`${args.join(' ')} failed`);
  }
}

function freePort(): Promise<number> {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.once('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const p = (s.address() as net.AddressInfo).port;
      s.close(() => resolve(p));
    });
  });
}

async function waitFor(url: string, ms = 20_000): Promise<void> {
  const t0 = Date.now();
  for (;;) {
    try {
      const r = await fetch(url);
      await r.arrayBuffer();
      if (r.status < 500) return;
    } catch { /* not up yet */ }
    if (Date.now() - t0 > ms) throw new Error(`${url} did not come up in ${ms} ms`);
    await new Promise((r) => setTimeout(r, 100));
  }
}

/** Raw bytes of one response with Accept-Encoding: br (no client-side decoding). */
function rawGet(url: string): Promise<{ status: number; headers: http.IncomingHttpHeaders; body: Buffer }> {
  return new Promise((resolve, reject) => {
    http.get(url, { headers: { 'accept-encoding': 'br' } }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => resolve({ status: res.statusCode!, headers: res.headers, body: Buffer.concat(chunks) }));
    }).on('error', reject);
  });
}

// ---- inputs: scene, store ----
const sceneLas = path.join(dir, `scene-${points}.las`);
if (!fs.existsSync(sceneLas)) {
  console.error(`generating a ${points}-point scene …`);
  run(['generate', '--points', points, '--out', sceneLas]);
}
const storeDir = path.join(dir, `store-tiles-${points}`);
{
  let ok = false;
  if (fs.existsSync(path.join(storeDir, 'catalog.sqlite'))) {
    const s = Store.open(storeDir, { create: false });
    ok = !!s.getDataset('scene');
    s.close();
  }
  if (!ok) {
    console.error(`ingesting ${sceneLas} …`);
    fs.rmSync(storeDir, { recursive: true, force: true });
    run(['ingest', sceneLas, '--into', storeDir, '--dataset', 'scene']);
  }
  run(['access', 'scene', '--store', storeDir, '--public']);
}

// ---- export every payload as a file under the API's URL path ----
const prefix = fs.mkdtempSync(path.join(dir, 'tiles-run-'));
const webroot = path.join(prefix, 'www');
const store = Store.open(storeDir, { create: false });
const meta = store.getDataset('scene')!;
const version = meta.dir.split('@')[1];
const nodeDir = path.join(webroot, 'api', 'datasets', 'scene', 'v', version, 'nodes');
fs.mkdirSync(nodeDir, { recursive: true });
const nodes = store.nodes('scene').filter((n) => n.byteSize > 0);
const payload = fs.readFileSync(store.nodesFile('scene'));
for (const n of nodes) fs.writeFileSync(path.join(nodeDir, n.key), payload.subarray(n.byteOffset, n.byteOffset + n.byteSize));
store.close();
const totalBytes = nodes.reduce((s, n) => s + n.byteSize, 0);
console.error(describePayloads(meta.pointCount, nodes));

// The same pseudo-random sequence of node URLs for both servers (xorshift, fixed seed).
const urls = nodeUrls('scene', version, nodes);

// ---- servers ----
let nginx: ChildProcess | undefined;
let vantage: ChildProcess | undefined;
const stopAll = (): void => {
  if (nginx && nginx.exitCode === null) nginx.kill('SIGTERM');
  if (vantage?.pid && vantage.exitCode === null) {
    try { process.kill(-vantage.pid, 'SIGTERM'); } catch { /* gone */ }
  }
};
const onSignal = (): void => {
  stopAll();
  fs.rmSync(prefix, { recursive: true, force: true });
  process.exit(130);
};
process.once('SIGINT', onSignal);
process.once('SIGTERM', onSignal);

interface Row { server: string; reqPerS: number; p50: number; p99: number; mbPerS: number; errors: number; non2xx: number }

async function drive(label: string, base: string): Promise<Row> {
  const r = await driveUrls(base, urls, connections, seconds);
  return {
    server: label, reqPerS: r.requests.average, p50: r.latency.p50, p99: r.latency.p99,
    mbPerS: r.throughput.average / 1e6, errors: r.errors + r.timeouts, non2xx: r.non2xx,
  };
}

try {
  ensureNginx();
  const nginxPort = await freePort();
  const user = os.userInfo();
  const conf = path.join(prefix, 'nginx.conf');
  fs.writeFileSync(conf, `
${user.uid === 0 ? `user ${user.username};` : '# runs as the current user'}
worker_processes 2;
daemon off;
pid ${prefix}/nginx.pid;
error_log ${prefix}/error.log warn;
events { worker_connections 4096; }
http {
  access_log off;
  sendfile on;
  tcp_nopush on;
  gzip off;
  keepalive_requests 1000000;
  client_body_temp_path ${prefix}/tmp-body;
  proxy_temp_path ${prefix}/tmp-proxy;
  fastcgi_temp_path ${prefix}/tmp-fastcgi;
  uwsgi_temp_path ${prefix}/tmp-uwsgi;
  scgi_temp_path ${prefix}/tmp-scgi;
  types { }
  default_type application/vnd.vantage.vpc2;
  server {
    listen 127.0.0.1:${nginxPort};
    root ${webroot};
    location /api/datasets/ {
      add_header Content-Encoding br;
      add_header Vary Accept-Encoding;
      add_header Cache-Control "public, max-age=31536000, immutable";
    }
  }
}
`);
  nginx = spawn(NGINX, ['-c', conf, '-p', prefix, '-e', path.join(prefix, 'error.log')], { stdio: ['ignore', 'inherit', 'inherit'] });
  const nginxUrl = `http://127.0.0.1:${nginxPort}`;

  vantage = spawn(process.execPath, [cli, 'serve', '--store', storeDir, '--port', '0', '--host', '127.0.0.1', '--workers', '2', '--json'], {
    stdio: ['ignore', 'pipe', 'inherit'], detached: true,
  });
  const vantageUrl = await new Promise<string>((resolve, reject) => {
    let out = '';
    vantage!.stdout!.on('data', (c: Buffer) => {
      out += c;
      try { resolve(JSON.parse(out).url); } catch { /* incomplete */ }
    });
    vantage!.once('exit', (code) => reject(new Error(`vantage serve exited with ${code}`)));
  });
  await waitFor(`${nginxUrl}${urls[0]}`);
  await waitFor(`${vantageUrl}/api/datasets`);

  // Both send the same bytes with the same coding.
  for (const u of urls.slice(0, 20)) {
    const [a, b] = await Promise.all([rawGet(nginxUrl + u), rawGet(vantageUrl + u)]);
    if (a.status !== 200 || b.status !== 200 || !a.body.equals(b.body) || a.headers['content-encoding'] !== 'br' || b.headers['content-encoding'] !== 'br') {
      throw new Error(`nginx and vantage disagree on ${u}: ${a.status}/${b.status}, ${a.body.length}/${b.body.length} bytes`);
    }
  }

  console.error(`driving each server: ${connections} connections, ${seconds} s, ${urls.length} URLs in a fixed random order, Accept-Encoding: br`);
  const rows = [await drive('nginx 1.22 (sendfile, 2 workers)', nginxUrl), await drive('vantage serve (node, 2 processes)', vantageUrl)];
  const ratio = rows[1].reqPerS / rows[0].reqPerS;
  const head = ['server', 'req/s', 'p50 ms', 'p99 ms', 'MB/s', 'errors', 'non-2xx'];
  const cells = rows.map((r) => [r.server, r.reqPerS.toFixed(0), r.p50.toFixed(1), r.p99.toFixed(1), r.mbPerS.toFixed(1), String(r.errors), String(r.non2xx)]);
  const w = head.map((h, i) => Math.max(h.length, ...cells.map((c) => c[i].length)));
  console.log(`\nnode payloads of a ${points}-point scene (${nodes.length} nodes, mean ${(totalBytes / nodes.length / 1024).toFixed(1)} KiB), ${os.cpus().length} CPUs, ${os.cpus()[0]?.model ?? ''}`);
  for (const r of [head, ...cells]) console.log(r.map((c, i) => (i === 0 ? c.padEnd(w[i]) : c.padStart(w[i]))).join('  '));
  console.log(`\nvantage / nginx requests/s: ${ratio.toFixed(2)} (target >= 0.5)`);
  if (rows.some((r) => r.errors || r.non2xx)) process.exitCode = 1;
} finally {
  stopAll();
  await new Promise((r) => setTimeout(r, 300));
  fs.rmSync(prefix, { recursive: true, force: true });
}
