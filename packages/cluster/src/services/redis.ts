/**
 * Redis for a local cluster and for tests: Debian's /usr/bin/redis-server on 127.0.0.1 (a free port unless one
 * is given), its data in `dir`. The queue's state (BullMQ jobs, their locks and results) lives only here, so
 * persistence is the append-only file, not snapshots (`--save ''`: no RDB forks on top of it):
 * `appendfsync everysec`. Why not `always`: every BullMQ command is a write (a job's add, its lock renewals,
 * its move to completed), and an fsync per write bounds the queue by the disk (measured here, see
 * docs/benchmarks.md "Cluster ingest"); what `everysec` can lose is the last second before a crash of the
 * Redis host itself (a killed worker or coordinator loses nothing: that is the lock/stall mechanism's job),
 * and the ingest coordinator that waits on such a job gets its error from the retry/stall machinery rather
 * than a silent loss of stored data: the store's catalog is in PostgreSQL, not here.
 * `noeviction` because BullMQ refuses any other policy (an evicted job key would lose the job).
 */
import fs from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { freePort, spawnService, stopPid, waitReady, type RunningService } from './process.ts';

export interface RedisOptions {
  dir: string;
  port?: number;
  detached?: boolean;
}

export const REDIS_SERVER = '/usr/bin/redis-server';

/** Sends PING over a raw socket; true on +PONG (what "answers" means for Redis). */
export function redisPing(port: number, host = '127.0.0.1'): Promise<boolean> {
  return new Promise((resolve) => {
    const c = net.connect({ port, host });
    let got = '';
    const done = (ok: boolean) => { c.destroy(); resolve(ok); };
    c.setTimeout(1000, () => done(false));
    c.once('connect', () => c.write('PING\r\n'));
    c.on('data', (d) => {
      got += d.toString('latin1');
      if (got.includes('\r\n')) done(got.startsWith('+PONG'));
    });
    c.once('error', () => done(false));
  });
}

function binary(): string {
  if (fs.existsSync(REDIS_SERVER)) return REDIS_SERVER;
  for (const p of (process.env.PATH ?? '').split(':')) if (p && fs.existsSync(path.join(p, 'redis-server'))) return path.join(p, 'redis-server');
  throw new Error(`redis-server was not found (looked for ${REDIS_SERVER} and on PATH); install Debian's redis-server (scripts/setup-cluster.sh does)`);
}

/** The pid of a Redis started detached on `dir` (its pid file), or 0. */
function pidIn(dir: string): number {
  try {
    const pid = Number(fs.readFileSync(path.join(dir, 'redis.pid'), 'utf8').trim()) || 0;
    if (pid) process.kill(pid, 0);
    return pid;
  } catch {
    return 0;
  }
}

/** Stops the Redis of a folder, also one started detached by another process (SIGTERM: Redis flushes its AOF and exits). */
export async function stopRedis(dir: string, graceMs = 10_000): Promise<void> {
  const pid = pidIn(path.resolve(dir));
  if (pid) await stopPid(pid, graceMs);
}

export async function startRedis(o: RedisOptions): Promise<RunningService> {
  const dir = path.resolve(o.dir);
  fs.mkdirSync(dir, { recursive: true });
  const running = pidIn(dir);
  if (running) throw new Error(`Redis already runs on ${dir} (pid ${running}); stop it first (stopRedis)`);
  const port = o.port ?? (await freePort());
  const proc = spawnService({
    name: 'redis',
    command: binary(),
    args: [
      '--port', String(port), '--bind', '127.0.0.1', '--protected-mode', 'yes', '--dir', dir,
      '--appendonly', 'yes', '--appendfsync', 'everysec', '--appenddirname', 'appendonly', '--save', '',
      '--maxmemory-policy', 'noeviction', '--daemonize', 'no', '--logfile', '',
      // Not Redis's own pid file: spawnService writes redis.pid when detached (the same name stopRedis reads).
    ],
    dir,
    detached: o.detached,
  });
  try {
    await waitReady('redis', proc, () => redisPing(port), 30_000);
  } catch (e) {
    await proc.stop(1000);
    throw e;
  }
  return {
    name: 'redis',
    url: `redis://127.0.0.1:${port}`,
    pid: proc.pid,
    dir,
    stop: async () => {
      await proc.stop(10_000);
      fs.rmSync(path.join(dir, 'redis.pid'), { force: true });
    },
  };
}
