/**
 * What every service of a local cluster shares: a free loopback port, a child process whose output goes to a
 * log file in the service's folder, readiness polling that names the service and quotes its log when it does
 * not come up, and a stop that escalates from SIGTERM to SIGKILL. Services run either attached (tests: they
 * die with the test process) or detached with a pid file (`scripts/cluster.sh up` returns while they run).
 */
import { spawn, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import path from 'node:path';

/** A running service: where it answers, and how to stop it. */
export interface RunningService {
  name: string;
  /** How clients reach it (`postgres://…`, `redis://…`, `http://…`). */
  url: string;
  pid: number;
  /** The service's folder: its data, its log (`<name>.log`), its pid file when detached. */
  dir: string;
  stop(): Promise<void>;
}

/** A TCP port on 127.0.0.1 that nothing listens on now (the kernel picks it). */
export function freePort(): Promise<number> {
  return new Promise((resolve, reject) => {
    const s = net.createServer();
    s.unref();
    s.on('error', reject);
    s.listen(0, '127.0.0.1', () => {
      const port = (s.address() as net.AddressInfo).port;
      s.close(() => resolve(port));
    });
  });
}

/** Whether something accepts TCP connections on 127.0.0.1:port. */
export function tcpOpen(port: number, host = '127.0.0.1'): Promise<boolean> {
  return new Promise((resolve) => {
    const c = net.connect({ port, host });
    const done = (ok: boolean) => { c.destroy(); resolve(ok); };
    c.setTimeout(1000, () => done(false));
    c.once('connect', () => done(true));
    c.once('error', () => done(false));
  });
}

/** Whether a GET of `url` answers with a status below 500 (any answer means it is serving). */
export async function httpAnswers(url: string): Promise<boolean> {
  try {
    const r = await fetch(url, { signal: AbortSignal.timeout(2000) });
    await r.arrayBuffer().catch(() => undefined);
    return r.status < 500;
  } catch {
    return false;
  }
}

const tail = (file: string, n = 20): string => {
  try {
    return fs.readFileSync(file, 'utf8').trimEnd().split('\n').slice(-n).join('\n');
  } catch {
    return '(no log)';
  }
};

export interface SpawnOptions {
  name: string;
  command: string;
  args: string[];
  /** The service's folder (created); the log is `<dir>/<name>.log`. */
  dir: string;
  env?: NodeJS.ProcessEnv;
  cwd?: string;
  /** Run as this system user (PostgreSQL refuses to run as root): through `runuser`, when we are root. */
  user?: string;
  /** Survive this process (pid file `<dir>/<name>.pid`); default false: the service dies with us. */
  detached?: boolean;
}

export interface ServiceProcess {
  pid: number;
  log: string;
  child: ChildProcess;
  /** Whether the process has exited. */
  exited(): boolean;
  /** SIGTERM, then SIGKILL after `graceMs`; resolves once it is gone. */
  stop(graceMs?: number): Promise<void>;
}

export function spawnService(o: SpawnOptions): ServiceProcess {
  fs.mkdirSync(o.dir, { recursive: true });
  const log = path.join(o.dir, `${o.name}.log`);
  const out = fs.openSync(log, 'a');
  const asUser = o.user && process.getuid?.() === 0;
  const command = asUser ? 'runuser' : o.command;
  const args = asUser ? ['-u', o.user!, '--', o.command, ...o.args] : o.args;
  const child = spawn(command, args, { cwd: o.cwd ?? o.dir, env: { ...process.env, ...o.env }, stdio: ['ignore', out, out], detached: !!o.detached });
  fs.closeSync(out);
  let gone = false;
  child.once('exit', () => (gone = true));
  child.once('error', () => (gone = true));
  if (o.detached) {
    child.unref();
    fs.writeFileSync(path.join(o.dir, `${o.name}.pid`), `${child.pid}\n`);
  }
  return {
    pid: child.pid ?? -1,
    log,
    child,
    exited: () => gone,
    stop: (graceMs = 5000) => stopPid(child.pid ?? -1, graceMs, () => gone),
  };
}

/** Whether a process of this pid exists (signal 0: nothing is sent). */
export const alive = (pid: number): boolean => {
  try {
    process.kill(pid, 0);
    return true;
  } catch {
    return false;
  }
};

/** SIGTERM a process, SIGKILL it after `graceMs`, and wait until it is gone. */
export async function stopPid(pid: number, graceMs = 5000, gone: () => boolean = () => !alive(pid)): Promise<void> {
  if (pid <= 0 || gone()) return;
  try {
    process.kill(pid, 'SIGTERM');
  } catch {
    return;
  }
  const until = Date.now() + graceMs;
  while (!gone() && Date.now() < until) await new Promise((r) => setTimeout(r, 50));
  if (!gone()) {
    try {
      process.kill(pid, 'SIGKILL');
    } catch {
      return;
    }
    while (!gone() && alive(pid)) await new Promise((r) => setTimeout(r, 20));
  }
}

/**
 * Polls `ready` until it holds. A process that exits meanwhile, or a timeout, is an error naming the service
 * and quoting the end of its log (what a user needs to see why it did not start).
 */
export async function waitReady(name: string, proc: ServiceProcess | null, ready: () => Promise<boolean>, timeoutMs = 30_000): Promise<void> {
  const until = Date.now() + timeoutMs;
  for (;;) {
    if (await ready()) return;
    if (proc?.exited()) throw new Error(`${name} exited while starting; the end of ${proc.log}:\n${tail(proc.log)}`);
    if (Date.now() > until) {
      await proc?.stop(1000);
      throw new Error(`${name} did not answer within ${Math.round(timeoutMs / 1000)} s${proc ? `; the end of ${proc.log}:\n${tail(proc.log)}` : ''}`);
    }
    await new Promise((r) => setTimeout(r, 100));
  }
}
