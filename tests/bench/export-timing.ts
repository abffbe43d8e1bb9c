/**
 * Timing of one command for `npm run bench:export`: wall seconds, and the CPU seconds of the command and
 * everything it waited for (its worker processes included: py3dtiles' process pool, the CLI's re-executed
 * node). CPU time is the steadier figure on this shared 2-core machine (wall time follows the other
 * sessions' load; CPU time far less), so both are printed.
 */
import { execFileSync, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';

const TICK = Number(execFileSync('getconf', ['CLK_TCK'], { encoding: 'utf8' }).trim()) || 100;

/** This process's waited-for children's user + system CPU seconds (cutime + cstime of /proc/self/stat). */
function childCpu(): number {
  const s = fs.readFileSync('/proc/self/stat', 'utf8');
  const f = s.slice(s.lastIndexOf(')') + 2).split(' '); // fields from the 3rd on
  return (Number(f[13]) + Number(f[14])) / TICK; // fields 16 and 17
}

export interface Timed { wallS: number; cpuS: number; stdout: string; stderr: string; load1: number }

/** Runs `cmd args` to its end; throws with its output when it fails. */
export function timed(cmd: string, args: string[], opts: { cwd?: string; env?: NodeJS.ProcessEnv; timeoutS?: number } = {}): Timed {
  const c0 = childCpu(), t0 = performance.now();
  const r = spawnSync(cmd, args, { encoding: 'utf8', maxBuffer: 1 << 28, cwd: opts.cwd, env: opts.env ?? process.env, timeout: (opts.timeoutS ?? 1800) * 1000, killSignal: 'SIGKILL' });
  const wallS = (performance.now() - t0) / 1000, cpuS = childCpu() - c0;
  if (r.status !== 0) throw new Error(`${cmd} ${args.join(' ')}: exit ${r.status ?? r.signal}\n${r.stderr?.slice(-4000)}\n${r.stdout?.slice(-2000)}`);
  return { wallS, cpuS, stdout: r.stdout, stderr: r.stderr, load1: os.loadavg()[0]! };
}

export const loadText = (): string => os.loadavg().map((x) => x.toFixed(2)).join(' / ');
