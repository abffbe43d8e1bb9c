/**
 * `scripts/cluster.sh up|down|status`: the local cluster (packages/cluster/src/local.ts) as detached processes
 * that outlive this script. Data, logs and pid files under ${VANTAGE_CLUSTER_DIR:-.vantage/cluster}; what runs
 * where is kept in <dir>/cluster.json (0600: it holds the S3 and database credentials), so `down` and `status`
 * from another shell find the parts, and `up` again reuses the same ports (the same URLs) and data.
 *
 *   up      starts what is not running (idempotent: a cluster whose parts all answer is left as it is; one
 *           with a part down is stopped and started again on its data) and returns once every part answers
 *   down    stops every part (nginx first, the engines last); the data stays
 *   status  each part, its address and whether it answers; exit code 0 only when all do
 *
 * VANTAGE_CLUSTER_PORT (8081), VANTAGE_CLUSTER_SERVERS (2), VANTAGE_CLUSTER_WORKERS (2) size it.
 */
import fs from 'node:fs';
import path from 'node:path';
import { NGINX_STATUS_PATH, alive, clusterPort, httpAnswers, redisPing, startLocalCluster, stopPid, stopPostgres, stopRedis, tcpOpen } from '@vantage/cluster';

type Kind = 'seaweedfs' | 'postgres' | 'redis' | 'nginx' | 'server' | 'worker';
interface Part { name: string; kind: Kind; url: string; pid: number; dir: string }
interface State { url: string; storage: string; db: string; redis: string; env: Record<string, string>; parts: Part[]; ports: { seaweedfs: number; postgres: number; redis: number; servers: number[]; nginx: number } }

const dir = path.resolve(process.env.VANTAGE_CLUSTER_DIR || '.vantage/cluster');
const stateFile = path.join(dir, 'cluster.json');

const count = (name: string, dflt: number, min: number): number => {
  const v = process.env[name];
  if (v === undefined || v === '') return dflt;
  const n = Number(v);
  if (!Number.isInteger(n) || n < min || n > 32) throw new Error(`${name} must be a whole number ${min}…32, got "${v}"`);
  return n;
};

const portOf = (url: string): number => Number(new URL(url.replace(/^(postgres|redis)/, 'http')).port);

/** Whether a part answers as its kind does: HTTP for nginx, replicas and S3, a PING for Redis, TCP for PostgreSQL. */
async function answers(p: Part): Promise<boolean> {
  if (!alive(p.pid) && p.kind !== 'postgres') return false;
  switch (p.kind) {
    case 'nginx': return httpAnswers(`${p.url}${NGINX_STATUS_PATH}`);
    case 'server': return httpAnswers(`${p.url}/api/datasets`);
    case 'seaweedfs': return httpAnswers(p.url);
    case 'redis': return redisPing(portOf(p.url));
    case 'postgres': return tcpOpen(portOf(p.url));
    case 'worker': return alive(p.pid);
  }
}

function readState(): State | null {
  try {
    return JSON.parse(fs.readFileSync(stateFile, 'utf8')) as State;
  } catch {
    return null;
  }
}

async function down(state: State): Promise<void> {
  const order: Kind[] = ['nginx', 'server', 'worker', 'redis', 'postgres', 'seaweedfs'];
  for (const kind of order) {
    await Promise.all(state.parts.filter((p) => p.kind === kind).map(async (p) => {
      if (kind === 'postgres') return stopPostgres(p.dir);
      if (kind === 'redis') return stopRedis(p.dir);
      return stopPid(p.pid, 8000);
    }));
  }
  for (const p of state.parts) fs.rmSync(path.join(p.dir, `${p.kind === 'server' || p.kind === 'worker' ? p.name : p.kind}.pid`), { force: true });
}

async function status(state: State | null): Promise<boolean> {
  if (!state?.parts.length) {
    console.log(`no cluster running in ${dir} (scripts/cluster.sh up starts one)`);
    return false;
  }
  let all = true;
  for (const p of state.parts) {
    const ok = await answers(p);
    all &&= ok;
    console.log(`${p.name.padEnd(10)} ${(p.kind === 'worker' ? `pid ${p.pid}` : p.url.replace(/\/\/[^@/]*@/, '//')).padEnd(44)} ${ok ? 'answers' : 'DOWN'}`);
  }
  return all;
}

async function up(): Promise<void> {
  const old = readState();
  if (old?.parts.length) {
    const states = await Promise.all(old.parts.map(answers));
    if (states.every(Boolean)) {
      console.log(`the cluster is up already: ${old.url}`);
      await status(old);
      return;
    }
    console.error(`cluster: ${old.parts.filter((_, i) => !states[i]).map((p) => p.name).join(', ')} not answering; restarting the cluster on its data`);
    await down(old);
  }
  const port = old?.ports.nginx ?? clusterPort();
  const c = await startLocalCluster({
    dir, port, detached: true,
    servers: count('VANTAGE_CLUSTER_SERVERS', 2, 1),
    workers: count('VANTAGE_CLUSTER_WORKERS', 2, 0),
    ports: old ? { seaweedfs: old.ports.seaweedfs, postgres: old.ports.postgres, redis: old.ports.redis, servers: old.ports.servers } : undefined,
  });
  const [s3, pg, redis, nginx] = c.services;
  const parts: Part[] = [
    { name: 'seaweedfs', kind: 'seaweedfs', url: s3.url, pid: s3.pid, dir: s3.dir },
    { name: 'postgres', kind: 'postgres', url: pg.url, pid: pg.pid, dir: pg.dir },
    { name: 'redis', kind: 'redis', url: redis.url, pid: redis.pid, dir: redis.dir },
    ...c.servers.map((s) => ({ name: s.name, kind: 'server' as const, url: s.url, pid: s.pid, dir: s.dir })),
    ...c.workers.map((w) => ({ name: w.name, kind: 'worker' as const, url: w.url, pid: w.pid, dir: w.dir })),
    { name: 'nginx', kind: 'nginx', url: nginx.url, pid: nginx.pid, dir: nginx.dir },
  ];
  const state: State = {
    url: c.url, storage: c.storage, db: c.db, redis: c.redis, env: c.env, parts,
    ports: { seaweedfs: portOf(s3.url), postgres: portOf(pg.url), redis: portOf(redis.url), servers: c.servers.map((s) => portOf(s.url)), nginx: port },
  };
  fs.writeFileSync(stateFile, JSON.stringify(state, null, 2) + '\n', { mode: 0o600 });
  // Environment a shell can source to run `vantage ingest|worker|serve` against this cluster.
  fs.writeFileSync(path.join(dir, 'env'), Object.entries(c.env).map(([k, v]) => `export ${k}='${v.replace(/'/g, `'\\''`)}'\n`).join(''), { mode: 0o600 });
  console.log(`the cluster is up: ${c.url} (${c.servers.length} servers, ${c.workers.length} workers)`);
  const envFile = path.join(dir, 'env');
  const shown = path.relative(process.cwd(), envFile);
  console.log(`join it from a shell: source ${shown.startsWith('..') ? envFile : shown}`);
  await status(state);
}

async function main(cmd: string | undefined): Promise<number> {
  if (cmd === 'up') {
    await up();
    return 0;
  }
  if (cmd === 'down') {
    const state = readState();
    if (!state?.parts.length) {
      console.log(`no cluster in ${dir}`);
      return 0;
    }
    await down(state);
    fs.rmSync(path.join(dir, 'env'), { force: true });
    // The ports stay recorded (a later `up` reuses them); the pids are gone.
    fs.writeFileSync(stateFile, JSON.stringify({ ...state, parts: [] }, null, 2) + '\n', { mode: 0o600 });
    console.log(`the cluster in ${dir} is stopped (its data stays)`);
    return 0;
  }
  if (cmd === 'status') return (await status(readState())) ? 0 : 3;
  console.error('usage: scripts/cluster.sh up|down|status');
  return 2;
}

main(process.argv[2]).then((code) => process.exit(code), (e) => {
  console.error(`cluster: ${(e as Error).message}`);
  process.exit(1);
});
