/** Worker processes of the cluster pipeline tests and benchmark (cluster-worker-child.ts), and a scene file. */
import { spawn, type ChildProcess } from 'node:child_process';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { createPointWriter } from '@vantage/las';
import { describeScene, generateScene } from '@vantage/scene';

const here = path.dirname(fileURLToPath(import.meta.url));

export interface WorkerChild {
  child: ChildProcess;
  /** Every stdout line so far. */
  lines: string[];
  ready: Promise<void>;
  /** Resolves on the next line matching `re`. */
  waitLine(re: RegExp, timeoutMs?: number): Promise<string>;
  /** Job ids this worker started and did not finish. */
  unfinished(): string[];
  done(): string[];
  stop(): Promise<void>;
}

export function spawnPipelineWorker(redis: string, storage: string, env: Record<string, string>, threads = 1, concurrency = 1): WorkerChild {
  const child = spawn(process.execPath, ['--import', 'tsx', path.join(here, 'cluster-worker-child.ts'), redis, storage, String(threads), String(concurrency)], {
    stdio: ['ignore', 'pipe', 'inherit'], env: { ...process.env, ...env },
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
    const t = setTimeout(() => reject(new Error(`worker ${child.pid}: no line matching ${re} in ${timeoutMs} ms (got: ${lines.slice(-5).join(' | ')})`)), timeoutMs);
    waiters.push({ re, resolve: (l) => { clearTimeout(t); resolve(l); } });
    void exited.then(() => { clearTimeout(t); reject(new Error(`worker ${child.pid} exited before a line matching ${re}`)); });
  });
  const ids = (kind: string) => lines.filter((l) => l.startsWith(`${kind} `)).map((l) => l.split(' ')[1]);
  return {
    child, lines, waitLine,
    ready: waitLine(/^worker ready$/).then(() => undefined),
    unfinished: () => { const d = new Set(ids('done')); return ids('start').filter((i) => !d.has(i)); },
    done: () => ids('done'),
    async stop() {
      if (child.exitCode !== null || child.signalCode !== null) return;
      child.kill('SIGTERM');
      const t = setTimeout(() => child.kill('SIGKILL'), 10_000);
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
