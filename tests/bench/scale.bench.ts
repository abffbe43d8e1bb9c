/**
 * npm run bench:scale — ingests generated scenes of 100 M, 300 M and 1 B points with `--memory 4G`,
 * streamed from the generator (`vantage ingest --scene <n>`: no input file), and prints for each: points/s,
 * peak RSS of the whole process tree, disk used (the work folder's peak: spill files and the dataset being
 * written; the final store), bytes per point, the phases' seconds, and the ratios between sizes (how the
 * cost grows with the size). Goal (issue 17): 1 B points in under 20 minutes, peak RSS under 4 GiB.
 *
 * Options: SCALE_SIZES (default 100M,300M,1B), SCALE_MEMORY (default 4G), SCALE_WORKERS (default: the
 * CLI's, all cores), SCALE_DIR (default .vantage/bench/scale; each size's store is deleted after it is
 * measured unless SCALE_KEEP=1), SCALE_TIMEOUT_S (default 1800: a run past it is stopped and reported),
 * SCALE_UNTIL=HH:MM (UTC: no run goes on past it, none starts within a minute of it).
 * Results also go to <SCALE_DIR>/results.json.
 */
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { spaceNeeded } from '@vantage/lod';
import { REPO_ROOT } from '../data.ts';
import { cpuBetween, diskUsage, startSampling, type Peaks } from './scale/sample.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const dir = path.resolve(REPO_ROOT, process.env.SCALE_DIR ?? '.vantage/bench/scale');
const sizes = (process.env.SCALE_SIZES ?? '100M,300M,1B').split(',').map((s) => s.trim()).filter(Boolean);
const memory = process.env.SCALE_MEMORY ?? '4G';
const workers = process.env.SCALE_WORKERS;
const keep = process.env.SCALE_KEEP === '1';
const timeoutS = Number(process.env.SCALE_TIMEOUT_S ?? 1800);
/** SCALE_UNTIL=HH:MM (UTC, today): no run goes on past it (on a shared machine, the end of one's slot). */
const until = ((): number => {
  const m = /^(\d\d):(\d\d)$/.exec(process.env.SCALE_UNTIL ?? '');
  if (!m) return Infinity;
  const d = new Date();
  d.setUTCHours(Number(m[1]), Number(m[2]), 0, 0);
  return d.getTime();
})();
/** PDRF 7, what the scene generator writes. */
const RECORD_LENGTH = 36;

function count(s: string): number {
  const m = /^(\d+(?:\.\d+)?)([kmb]?)$/i.exec(s);
  if (!m) throw new Error(`SCALE_SIZES: "${s}" is not a count (examples: 100M, 1B)`);
  return Math.round(Number(m[1]) * { '': 1, k: 1e3, m: 1e6, b: 1e9 }[m[2]!.toLowerCase()]!);
}

const gib = (b: number): string => (b / 2 ** 30).toFixed(2);
const fmt = (n: number): string => n.toLocaleString('en-US');

function machine(): { load: number[]; freeDisk: number; cpus: string; cores: number; node: string } {
  const st = fs.statfsSync(fs.existsSync(dir) ? dir : REPO_ROOT);
  return { load: os.loadavg().map((l) => Math.round(l * 100) / 100), freeDisk: st.bavail * st.bsize, cpus: os.cpus()[0]?.model ?? '?', cores: os.availableParallelism(), node: process.version };
}

interface Dataset { points: number; nodes: number; depth: number; bytes: number; bytesPerPoint: number; seconds: number; peakRss: number; phases: Record<string, number> }

interface Row {
  size: string; points: number; command: string; commandS: number; ingestS: number; ptsPerS: number;
  peaks: Peaks; ingestPeakRss: number; storeBytes: number; nodesBytes: number; bytesPerPoint: number; nodes: number; depth: number;
  phases: Record<string, number>; before: ReturnType<typeof machine>; after: ReturnType<typeof machine>;
}

/** One `vantage ingest --scene` process, sampled while it runs. */
function ingestScene(points: number, store: string, id: string): Promise<{ out: Dataset; seconds: number; peaks: Peaks; command: string }> {
  const args = ['ingest', '--scene', String(points), '--memory', memory, '--into', store, '--dataset', id, '--json', ...(workers ? ['--workers', workers] : [])];
  const command = `vantage ${args.join(' ')}`;
  return new Promise((resolve, reject) => {
    const t0 = performance.now();
    const child = spawn(process.execPath, [cli, ...args], { stdio: ['ignore', 'pipe', 'inherit'] });
    const sampling = startSampling(child.pid!, store);
    let stdout = '';
    child.stdout.on('data', (d: Buffer) => { stdout += d; });
    const limitS = Math.min(timeoutS, (until - Date.now()) / 1000);
    const stop = setTimeout(() => {
      process.stderr.write(`scale: ${command} still running after ${limitS.toFixed(0)} s (SCALE_TIMEOUT_S / SCALE_UNTIL): stopped\n`);
      child.kill('SIGTERM');
    }, limitS * 1000);
    child.once('error', reject);
    child.once('exit', (code, signal) => {
      clearTimeout(stop);
      const peaks = sampling.stop();
      const seconds = (performance.now() - t0) / 1000;
      if (code !== 0) return reject(new Error(`${command}: exit ${code ?? signal} after ${seconds.toFixed(0)} s`));
      try {
        resolve({ out: (JSON.parse(stdout) as { datasets: Dataset[] }).datasets[0]!, seconds, peaks, command });
      } catch (e) {
        reject(new Error(`${command}: no JSON result (${(e as Error).message})`));
      }
    });
  });
}

async function bench(size: string): Promise<Row> {
  const points = count(size);
  const store = path.join(dir, `store-${size.toLowerCase()}`);
  fs.rmSync(store, { recursive: true, force: true });
  fs.mkdirSync(dir, { recursive: true });
  const before = machine();
  const need = spaceNeeded(points, RECORD_LENGTH);
  process.stderr.write(`scale: ${size} (${fmt(points)} points): needs about ${gib(need.total)} GiB of disk, ${gib(before.freeDisk)} GiB free, load ${before.load.join(' ')}\n`);
  const id = `scale-${size.toLowerCase()}`;
  const r = await ingestScene(points, store, id);
  const storeBytes = diskUsage(store);
  const after = machine();
  if (!keep) fs.rmSync(store, { recursive: true, force: true });
  return {
    size, points, command: r.command, commandS: r.seconds, ingestS: r.out.seconds, ptsPerS: points / r.seconds,
    peaks: r.peaks, ingestPeakRss: r.out.peakRss, storeBytes, nodesBytes: r.out.bytes, bytesPerPoint: r.out.bytesPerPoint,
    nodes: r.out.nodes, depth: r.out.depth, phases: r.out.phases, before, after,
  };
}

function print(unsorted: Row[]): void {
  // smallest first: the growth table compares each size with it
  const rows = [...unsorted].sort((a, b) => a.points - b.points);
  const lines: string[] = [];
  lines.push(`Machine: ${rows[0]?.before.cores} cores (${rows[0]?.before.cpus}), Node ${process.version}, --memory ${memory}${workers ? `, --workers ${workers}` : ''}`);
  lines.push('');
  lines.push('| points | command s | M pts/s | CPU s | CPU µs/pt | peak RSS tree GiB | largest process HWM GiB | ingest peakRss GiB | work folder peak GiB | final store GiB | nodes.bin B/pt | store B/pt | nodes | depth | load before / after | free disk before GiB |');
  lines.push('|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|---:|');
  for (const r of rows) {
    lines.push(`| ${fmt(r.points)} | ${r.commandS.toFixed(0)} | ${(r.ptsPerS / 1e6).toFixed(3)} | ${r.peaks.cpu.toFixed(0)} | ${(r.peaks.cpu / r.points * 1e6).toFixed(2)} | ${gib(r.peaks.treeRss)} | ${gib(r.peaks.processHwm)} | ${gib(r.ingestPeakRss)} | ${gib(r.peaks.work)} | ${gib(r.storeBytes)} | ${r.bytesPerPoint.toFixed(2)} | ${(r.storeBytes / r.points).toFixed(2)} | ${fmt(r.nodes)} | ${r.depth} | ${r.before.load[0]} / ${r.after.load[0]} | ${gib(r.before.freeDisk)} |`);
  }
  lines.push('');
  const phases = [...new Set(rows.flatMap((r) => Object.keys(r.phases)))];
  lines.push('Phases: wall seconds / CPU seconds of the process tree (start-up before the ingest: in the first phase)');
  lines.push('');
  lines.push(`| points | ${phases.join(' | ')} |`);
  lines.push(`|---:|${phases.map(() => '---:').join('|')}|`);
  for (const r of rows) {
    // the ingest's clock starts after the process's start-up, which the first phase takes here
    let t = 0;
    const cells = phases.map((p, i) => {
      const wall = (r.phases[p] ?? 0) + (i === 0 ? r.commandS - r.ingestS : 0);
      const cpu = cpuBetween(r.peaks.cpuSeries, t, t + wall);
      t += wall;
      return `${wall.toFixed(1)} / ${cpu.toFixed(1)}`;
    });
    lines.push(`| ${fmt(r.points)} | ${cells.join(' | ')} |`);
  }
  if (rows.length > 1) {
    lines.push('');
    lines.push('Growth against the smallest size (1.00 = linear: the cost per point stays the same):');
    lines.push('');
    lines.push('| points | × points | × seconds | seconds per point | CPU per point | work-folder peak per point | store per point | peak RSS |');
    lines.push('|---:|---:|---:|---:|---:|---:|---:|---:|');
    const b = rows[0]!;
    for (const r of rows) {
      const k = r.points / b.points;
      lines.push(`| ${fmt(r.points)} | ${k.toFixed(1)} | ${(r.commandS / b.commandS).toFixed(2)} | ${(r.commandS / b.commandS / k).toFixed(2)} | ${(r.peaks.cpu / b.peaks.cpu / k).toFixed(2)} | ${(r.peaks.work / b.peaks.work / k).toFixed(2)} | ${(r.storeBytes / b.storeBytes / k).toFixed(2)} | ${(r.peaks.treeRss / b.peaks.treeRss).toFixed(2)} |`);
    }
  }
  const billion = rows.find((r) => r.points >= 1e9);
  if (billion) {
    lines.push('');
    lines.push(`Goal (issue 17): 1 B points in under 20 minutes with peak RSS under 4 GiB: ${(billion.commandS / 60).toFixed(1)} min ` +
      `(${billion.commandS < 1200 ? 'met' : 'not met'}), peak RSS of the tree ${gib(billion.peaks.treeRss)} GiB (${billion.peaks.treeRss < 4 * 2 ** 30 ? 'met' : 'not met'}), ` +
      `machine load ${billion.before.load[0]} before and ${billion.after.load[0]} after`);
  }
  lines.push('');
  for (const r of rows) lines.push(`- ${r.size}: \`${r.command.replace(dir, '<SCALE_DIR>')}\``);
  process.stdout.write(`${lines.join('\n')}\n`);
}

const rows: Row[] = [];
for (const s of sizes) {
  if (until - Date.now() < 60_000) {
    process.stderr.write(`scale: ${s} not started: SCALE_UNTIL ${process.env.SCALE_UNTIL} is less than a minute away\n`);
    break;
  }
  try {
    rows.push(await bench(s));
  } catch (e) {
    // a run stopped or failed: what was measured is printed, its store goes
    process.stderr.write(`scale: ${s}: ${(e as Error).message}\n`);
    if (!keep) fs.rmSync(path.join(dir, `store-${s.toLowerCase()}`), { recursive: true, force: true });
    process.exitCode = 1;
    break;
  }
  fs.writeFileSync(path.join(dir, 'results.json'), JSON.stringify(rows, null, 2));
  print(rows);
}
