/**
 * npm run bench:cluster — tile throughput of cluster mode: node payload requests through nginx with 1 and 2
 * `vantage serve` replicas, against the same requests sent straight to one replica (what the balancer costs).
 *
 * Starts a local cluster (packages/cluster/src/local.ts: SeaweedFS, PostgreSQL, Redis, 2 replicas, nginx) in a
 * fresh folder under .tmp/, ingests a generated scene (BENCH_POINTS, default 3M; the LAS is kept under
 * .tmp/bench-cluster and reused) into it (payloads in S3, catalog in PostgreSQL), makes it public, and drives
 * autocannon with the same pseudo-random sequence of node URLs as bench:tiles (Accept-Encoding: br,
 * BENCH_CONNECTIONS = 50 connections, BENCH_SECONDS = 10 s each, after a warm-up pass that also fills each
 * replica's in-memory payload cache from S3), the three setups interleaved BENCH_ROUNDS (3) times. Prints the
 * median requests/s (and range), p50/p99 latency and MB/s of each setup.
 * Everything runs on this machine: autocannon, nginx, the replicas and the engines share its CPUs.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { freePort, startLocalCluster } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { Store } from '@vantage/store';
import { REPO_ROOT } from '../data.ts';
import { describePayloads, driveUrls, nodeUrls, type CannonResult } from './node-urls.ts';


const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const points = process.env.BENCH_POINTS ?? '3M';
const connections = Number(process.env.BENCH_CONNECTIONS ?? 50);
const seconds = Number(process.env.BENCH_SECONDS ?? 10);
const rounds = Number(process.env.BENCH_ROUNDS ?? 3);
const keep = path.join(REPO_ROOT, '.tmp', 'bench-cluster');
fs.mkdirSync(keep, { recursive: true });
const sceneLas = path.join(keep, `scene-${points}.las`);
if (!fs.existsSync(sceneLas)) {
  console.error(`generating ${sceneLas} …`);
  execFileSync(process.execPath, [cli, 'generate', '--points', points, '--out', sceneLas, '--json'], { stdio: ['ignore', 'ignore', 'inherit'] });
}

const work = fs.mkdtempSync(path.join(keep, 'run-'));
console.error('starting the cluster (SeaweedFS, PostgreSQL, Redis, 2 replicas, nginx) …');
const t0 = Date.now();
const c = await startLocalCluster({ dir: path.join(work, 'cluster'), port: await freePort(), servers: 2, workers: 0 }).catch((e) => {
  fs.rmSync(work, { recursive: true, force: true });
  throw e;
});
console.error(`cluster up in ${((Date.now() - t0) / 1000).toFixed(1)} s: ${c.url}`);
const stop = async (): Promise<void> => {
  await c.stop().catch((e) => console.error(`stopping: ${(e as Error).message}`));
  fs.rmSync(work, { recursive: true, force: true });
};
process.once('SIGINT', () => void stop().then(() => process.exit(130)));

interface Row { setup: string; reqPerS: number; p50: number; p99: number; mbPerS: number; errors: number; non2xx: number; range: [number, number] }
const rows: Row[] = [];
try {
  Object.assign(process.env, c.env);
  const t1 = Date.now();
  await ingest(path.join(work, 'coordinator'), [sceneLas], { id: 'scene', openStore: (d) => Store.connect(d, { create: true, storage: c.storage, db: c.db }) });
  console.error(`ingested into S3 + PostgreSQL in ${((Date.now() - t1) / 1000).toFixed(1)} s`);
  // Public: one row in the shared access database, which every replica reads.
  const { AccessControl } = await import('@vantage/access');
  const access = await AccessControl.open({ db: c.db, datasetExists: () => true });
  await access.datasets.set('scene', { public: true });
  await access.close();
  const reader = await Store.connect(path.join(work, 'reader'), { create: true, storage: c.storage, db: c.db });
  const meta = reader.getDataset('scene')!;
  const version = meta.dir.split('@')[1];
  const nodes = reader.nodes('scene').filter((n) => n.byteSize > 0);
  await reader.close();
  console.error(describePayloads(meta.pointCount, nodes));

  const urls = nodeUrls('scene', version, nodes);
  // Every replica must answer before it is measured (the catalog refresh is 1 s).
  for (const s of c.servers) {
    for (let i = 0; ; i++) {
      const r = await fetch(`${s.url}${urls[0]}`, { headers: { 'accept-encoding': 'br' } });
      await r.arrayBuffer();
      if (r.status === 200) break;
      if (i > 100) throw new Error(`${s.name} answers ${r.status} for ${urls[0]}`);
      await new Promise((res) => setTimeout(res, 100));
    }
  }

  const drive = (base: string): Promise<CannonResult> => driveUrls(base, urls, connections, seconds);
  // The setups interleaved, BENCH_ROUNDS times (default 3), each figure the median of its rounds: on a machine
  // whose load moves (other processes), one run of each would measure the load as much as the setup.
  const host = (u: string) => new URL(u).host;
  const setups: { name: string; prepare: () => Promise<void>; base: string }[] = [
    { name: 'direct to one replica', prepare: async () => undefined, base: c.servers[0].url },
    { name: 'nginx, 1 replica', prepare: () => c.nginx.setUpstreams([host(c.servers[0].url)]), base: c.url },
    { name: 'nginx, 2 replicas', prepare: () => c.nginx.setUpstreams(c.servers.map((s) => host(s.url))), base: c.url },
  ];
  const results = new Map<string, CannonResult[]>(setups.map((s) => [s.name, []]));
  for (let round = 1; round <= rounds; round++) {
    for (const s of setups) {
      await s.prepare();
      const r = await drive(s.base);
      results.get(s.name)!.push(r);
      console.error(`round ${round}, ${s.name}: ${Math.round(r.requests.average)} req/s (load ${os.loadavg()[0].toFixed(1)})`);
    }
  }
  const median = (xs: number[]): number => { const v = [...xs].sort((a, b) => a - b); return v[Math.floor(v.length / 2)]; };
  for (const [setup, rs] of results) {
    rows.push({
      setup, reqPerS: median(rs.map((r) => r.requests.average)), p50: median(rs.map((r) => r.latency.p50)), p99: median(rs.map((r) => r.latency.p99)),
      mbPerS: median(rs.map((r) => r.throughput.average)) / 1e6, errors: rs.reduce((n, r) => n + r.errors + r.timeouts, 0), non2xx: rs.reduce((n, r) => n + r.non2xx, 0),
      range: [Math.min(...rs.map((r) => r.requests.average)), Math.max(...rs.map((r) => r.requests.average))],
    });
  }
} finally {
  await stop();
}

const load = os.loadavg().map((l) => l.toFixed(1)).join(' ');
console.log(`\ncluster serving: ${points} points, ${connections} connections, ${seconds} s x ${rounds} rounds each (medians), ${os.availableParallelism()} cores, load at the end ${load}\n`);
console.log('| setup | req/s (median) | req/s range | p50 ms | p99 ms | MB/s | errors | non-2xx |');
console.log('|---|---:|---:|---:|---:|---:|---:|---:|');
for (const r of rows) console.log(`| ${r.setup} | ${Math.round(r.reqPerS)} | ${Math.round(r.range[0])}–${Math.round(r.range[1])} | ${r.p50} | ${r.p99} | ${r.mbPerS.toFixed(1)} | ${r.errors} | ${r.non2xx} |`);
fs.writeFileSync(path.join(keep, 'last.json'), JSON.stringify({ points, connections, seconds, rounds, cores: os.availableParallelism(), load, rows }, null, 2));
process.exit(rows.every((r) => r.errors === 0 && r.non2xx === 0) ? 0 : 1);
