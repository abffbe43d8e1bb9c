/**
 * The whole cluster topology on one machine, every part a real process on loopback: SeaweedFS (S3 payloads),
 * PostgreSQL (catalog, access, jobs, uploads), Redis (queue, pub-sub), N `vantage serve` replicas (stateless,
 * each on a free port, with a local cache folder of its own), M `vantage worker` processes, and nginx in front
 * of the replicas. The same processes, with the same flags, make a cluster across hosts (README "Cluster mode").
 *
 * Used by tests (attached: everything dies with the test process) and by `scripts/cluster.sh up` (detached:
 * pid files in each part's folder, the script returns while they run).
 */
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { clusterEnv, type ClusterSettings } from './config.ts';
import { startNginx, type RunningNginx } from './services/nginx.ts';
import { startPostgres } from './services/postgres.ts';
import { freePort, httpAnswers, spawnService, waitReady, type RunningService } from './services/process.ts';
import { startRedis } from './services/redis.ts';
import { startSeaweedfs } from './services/seaweedfs.ts';

export const REPO_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');
const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

/** The load balancer's port: VANTAGE_CLUSTER_PORT, else 8081 (the http://127.0.0.1:8081). */
export const clusterPort = (env: NodeJS.ProcessEnv = process.env): number => {
  const v = env.VANTAGE_CLUSTER_PORT;
  if (v === undefined || v === '') return 8081;
  const n = Number(v);
  if (!Number.isInteger(n) || n < 1 || n > 65535) throw new Error(`VANTAGE_CLUSTER_PORT must be a port 1…65535, got "${v}"`);
  return n;
};

export interface LocalClusterOptions {
  dir: string;
  /** nginx's port; default VANTAGE_CLUSTER_PORT or 8081. */
  port?: number;
  /** `vantage serve` replicas (default 2). */
  servers?: number;
  /** `vantage worker` processes (default 2). */
  workers?: number;
  detached?: boolean;
  /** Ports to reuse (a cluster started again on its folder keeps its URLs); free ones otherwise. */
  ports?: { seaweedfs?: number; postgres?: number; redis?: number; servers?: number[] };
  /** Concurrency of each worker process (default 1: one task per process, processes are the unit of scale). */
  workerConcurrency?: number;
}

export interface LocalCluster {
  /** nginx: where clients go. */
  url: string;
  storage: string;
  db: string;
  redis: string;
  /** What a `vantage` process needs to join this cluster: VANTAGE_STORAGE/DB/REDIS and the S3 credentials. */
  env: Record<string, string>;
  servers: RunningService[];
  workers: RunningService[];
  /** SeaweedFS, PostgreSQL, Redis, nginx (in start order). */
  services: RunningService[];
  nginx: RunningNginx;
  /** Starts another replica (or one in place of a dead one) and puts the replicas that answer behind nginx. */
  addServer(): Promise<RunningService>;
  /** Starts another worker process. */
  addWorker(): Promise<RunningService>;
  /** Stops everything, in the reverse order of the start. */
  stop(): Promise<void>;
}

/**
 * A `vantage` command as its own process with the pid being the command itself (not the bin launcher, which
 * re-executes with allocator settings: setting them here makes it run the command in place), so a SIGKILL of
 * `pid` is a SIGKILL of the server or worker.
 */
function vantageProcess(o: { name: string; dir: string; args: string[]; env: Record<string, string>; detached?: boolean }) {
  return spawnService({
    name: o.name,
    command: process.execPath,
    // As the launcher does: V8 optimising on the running thread (bin/vantage.js says why).
    args: ['--no-concurrent-recompilation', CLI, ...o.args],
    dir: o.dir,
    cwd: REPO_ROOT,
    env: { ...o.env, MALLOC_MMAP_THRESHOLD_: String(32 * 2 ** 20), MALLOC_TRIM_THRESHOLD_: String(32 * 2 ** 20), MALLOC_ARENA_MAX: '2' },
    detached: o.detached,
  });
}

/** A `vantage serve` replica on 127.0.0.1:port with its own local folder; ready once its API answers. */
export async function startServer(o: { dir: string; name: string; env: Record<string, string>; port?: number; detached?: boolean }): Promise<RunningService> {
  const port = o.port ?? (await freePort());
  const dir = path.resolve(o.dir);
  const proc = vantageProcess({ name: o.name, dir, env: o.env, detached: o.detached, args: ['serve', '--store', path.join(dir, 'store'), '--port', String(port), '--workers', '1'] });
  const url = `http://127.0.0.1:${port}`;
  await waitReady(o.name, proc, () => httpAnswers(`${url}/api/datasets`), 90_000);
  return { name: o.name, url, pid: proc.pid, dir, stop: () => proc.stop(8000) };
}

/** The line `vantage worker` prints once it takes tasks. */
export const WORKER_READY = /worker ready/;

/** A `vantage worker` process with its own local folder; ready once it says it takes tasks. */
export async function startWorker(o: { dir: string; name: string; env: Record<string, string>; concurrency?: number; detached?: boolean }): Promise<RunningService> {
  const dir = path.resolve(o.dir);
  const proc = vantageProcess({ name: o.name, dir, env: o.env, detached: o.detached, args: ['worker', '--store', path.join(dir, 'store'), '--concurrency', String(o.concurrency ?? 1)] });
  let from = 0;
  try {
    from = fs.statSync(proc.log).size;
  } catch {
    /* a new log */
  }
  const said = (): Promise<boolean> => {
    try {
      const fd = fs.openSync(proc.log, 'r');
      try {
        const size = fs.fstatSync(fd).size;
        const buf = Buffer.alloc(Math.max(0, size - from));
        fs.readSync(fd, buf, 0, buf.length, from);
        return Promise.resolve(WORKER_READY.test(buf.toString('utf8')));
      } finally {
        fs.closeSync(fd);
      }
    } catch {
      return Promise.resolve(false);
    }
  };
  await waitReady(o.name, proc, said, 90_000);
  return { name: o.name, url: `pid:${proc.pid}`, pid: proc.pid, dir, stop: () => proc.stop(8000) };
}

async function stopAll(parts: RunningService[]): Promise<void> {
  const errors: string[] = [];
  for (const p of [...parts].reverse()) {
    try {
      await p.stop();
    } catch (e) {
      errors.push(`${p.name}: ${(e as Error).message}`);
    }
  }
  if (errors.length) throw new Error(`stopping the cluster: ${errors.join('; ')}`);
}

export async function startLocalCluster(o: LocalClusterOptions): Promise<LocalCluster> {
  const dir = path.resolve(o.dir);
  const nServers = o.servers ?? 2;
  const nWorkers = o.workers ?? 2;
  if (!Number.isInteger(nServers) || nServers < 1) throw new Error(`servers must be at least 1, got ${o.servers}`);
  if (!Number.isInteger(nWorkers) || nWorkers < 0) throw new Error(`workers must be 0 or more, got ${o.workers}`);
  const port = o.port ?? clusterPort();
  fs.mkdirSync(dir, { recursive: true });
  const started: RunningService[] = [];
  const servers: RunningService[] = [];
  const workers: RunningService[] = [];
  const keep = <T extends RunningService>(s: T): T => (started.push(s), s);
  try {
    // The engines first, side by side (each takes 0.1-2.5 s to answer).
    const [s3, pg, redis] = await Promise.all([
      startSeaweedfs({ dir: path.join(dir, 'seaweedfs'), port: o.ports?.seaweedfs, detached: o.detached }).then(keep),
      startPostgres({ dir: path.join(dir, 'postgres'), port: o.ports?.postgres, detached: o.detached }).then(keep),
      startRedis({ dir: path.join(dir, 'redis'), port: o.ports?.redis, detached: o.detached }).then(keep),
    ]);
    const settings: ClusterSettings = { storage: s3.storageUrl('vantage'), db: pg.url, redis: redis.url };
    const env = { ...s3.env, ...clusterEnv(settings) };
    let nextServer = 0;
    let nextWorker = 0;
    const serverPorts = [...(o.ports?.servers ?? [])];
    const addServerProcess = async () => {
      const name = `server-${++nextServer}`;
      const s = await startServer({ dir: path.join(dir, 'servers', name), name, env, port: serverPorts.shift(), detached: o.detached });
      servers.push(s);
      return s;
    };
    const addWorker = async () => {
      const name = `worker-${++nextWorker}`;
      const w = await startWorker({ dir: path.join(dir, 'workers', name), name, env, concurrency: o.workerConcurrency, detached: o.detached });
      workers.push(w);
      return w;
    };
    // The first replica alone: it applies every component's migrations (the others would only wait on the
    // migration lock); then the rest side by side.
    await addServerProcess();
    await Promise.all(Array.from({ length: nServers - 1 }, addServerProcess));
    await Promise.all(Array.from({ length: nWorkers }, addWorker));
    // In name order, whichever answered first.
    const byNumber = (a: RunningService, b: RunningService) => Number(a.name.split('-')[1]) - Number(b.name.split('-')[1]);
    servers.sort(byNumber);
    workers.sort(byNumber);
    const upstream = (s: RunningService) => new URL(s.url).host;
    const nginx = await startNginx({ dir: path.join(dir, 'nginx'), port, upstreams: servers.map(upstream), detached: o.detached });
    const services = [s3, pg, redis, nginx];
    return {
      url: nginx.url,
      storage: settings.storage!,
      db: settings.db!,
      redis: settings.redis!,
      env,
      servers,
      workers,
      services,
      nginx,
      async addServer() {
        const s = await addServerProcess();
        const live: RunningService[] = [];
        for (const r of servers) if (await httpAnswers(`${r.url}/api/datasets`)) live.push(r);
        await nginx.setUpstreams(live.map(upstream));
        return s;
      },
      addWorker,
      stop: () => stopAll([s3, pg, redis, ...servers, ...workers, nginx]),
    };
  } catch (e) {
    await stopAll([...started, ...servers, ...workers]).catch(() => undefined);
    throw e;
  }
}
