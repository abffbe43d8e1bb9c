/** `vantage worker` processes for the cluster pipeline tests and benchmark, and a scene file. */
import { spawn, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { createPointWriter } from '@vantage/las';
import { describeScene, generateScene } from '@vantage/scene';

export const REPO = fileURLToPath(new URL('../../..', import.meta.url));
const CLI = path.join(REPO, 'apps/cli/bin/vantage.js');

export interface WorkerChild {
  child: ChildProcess;
  /** The process that runs the tasks (the launcher bin/vantage.js starts it): what a test SIGKILLs. */
  pid(): number;
  /** Every stdout line so far. */
  lines: string[];
  ready: Promise<void>;
  /** Resolves on the next line matching `re`. */
  waitLine(re: RegExp, timeoutMs?: number): Promise<string>;
  /** Labels of the tasks it started and did not finish. */
  unfinished(): string[];
  /** Labels of the tasks it finished. */
  done(): string[];
  exited: Promise<void>;
  stop(): Promise<void>;
}

/** `vantage worker --redis … --storage … --concurrency n [--queue name]` with a local folder of its own under `dir`. */
export function spawnVantageWorker(o: { redis: string; storage: string; env: Record<string, string>; dir: string; concurrency?: number; queue?: string }): WorkerChild {
  const store = fs.mkdtempSync(path.join(o.dir, 'worker-'));
  const args = [CLI, 'worker', '--redis', o.redis, '--storage', o.storage, '--store', store, '--concurrency', String(o.concurrency ?? 1), ...(o.queue ? ['--queue', o.queue] : [])];
  const child = spawn(process.execPath, args, {
    stdio: ['ignore', 'pipe', 'inherit'], env: { ...process.env, ...o.env }, cwd: REPO,
  });
  const lines: string[] = [];
  const waiters: { re: RegExp; resolve: (l: string) => void }[] = [];
  let buf = '';
  child.stdout!.on('data', (d: Buffer) => {
    buf += d.toString('utf8');
    let nl;
    while ((nl = buf.indexOf('\n')) >= 0) {
      const line = buf.slice(0, nl);
      buf = buf.slice(nl + 1);
      lines.push(line);
      for (const w of waiters.splice(0)) (w.re.test(line) ? w.resolve(line) : waiters.push(w));
    }
  });
  const exited = new Promise<void>((r) => child.once('exit', () => r()));
  const waitLine = (re: RegExp, timeoutMs = 60_000) => new Promise<string>((resolve, reject) => {
    const t = setTimeout(() => reject(new Error(`vantage worker ${child.pid}: no line matching ${re} in ${timeoutMs} ms (got: ${lines.slice(-5).join(' | ')})`)), timeoutMs);
    waiters.push({ re, resolve: (l) => { clearTimeout(t); resolve(l); } });
    void exited.then(() => { clearTimeout(t); reject(new Error(`vantage worker ${child.pid} exited before a line matching ${re}`)); });
  });
  // "task start: <label> (attempt n)" / "task done: <label> in <ms> ms" (apps/cli/src/worker.ts)
  const labels = (re: RegExp) => lines.map((l) => re.exec(l)?.[1]).filter((x): x is string => !!x);
  const done = () => labels(/^task done: (.*) in \d+ ms$/);
  return {
    child, lines, waitLine, exited, done,
    ready: waitLine(/^worker ready: /).then(() => undefined),
    pid: () => Number(/pid (\d+)/.exec(lines.find((l) => l.startsWith('worker ready: ')) ?? '')?.[1] ?? child.pid),
    unfinished: () => { const d = new Set(done()); return labels(/^task start: (.*) \(attempt \d+\)$/).filter((l) => !d.has(l)); },
    async stop() {
      if (child.exitCode !== null || child.signalCode !== null) return;
      child.kill('SIGTERM');
      const t = setTimeout(() => child.kill('SIGKILL'), 15_000);
      await exited;
      clearTimeout(t);
    },
  };
}

/** A generated scene as a LAS 1.4 file. */
export async function writeScene(file: string, points: number, seed: number): Promise<void> {
  const opts = { points, seed };
  const sc = describeScene(opts);
  const w = await createPointWriter(file, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
}
