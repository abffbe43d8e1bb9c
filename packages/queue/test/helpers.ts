/** A worker process of its own (tests kill it): tsx runs worker-child.ts with the given queue and behaviour. */
import { spawn, type ChildProcess } from 'node:child_process';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));

export function spawnWorkerChild(redis: string, name: string, mode: 'hang' | 'echo'): { child: ChildProcess; started: Promise<void>; running: Promise<void> } {
  const child = spawn(process.execPath, ['--import', 'tsx', path.join(here, 'worker-child.ts'), redis, name, mode], { stdio: ['ignore', 'pipe', 'inherit'] });
  let out = '';
  let onStarted: () => void, onRunning: () => void;
  const started = new Promise<void>((r) => (onStarted = r));
  const running = new Promise<void>((r) => (onRunning = r));
  child.stdout!.on('data', (d) => {
    out += d;
    if (out.includes('ready')) onStarted();
    if (out.includes('running')) onRunning();
  });
  return { child, started, running };
}
