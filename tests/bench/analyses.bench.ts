/**
 * npm run bench:analyses — throughput and peak memory of the analyses of issue 13, each run as a user runs it
 * (`vantage run <plan> --memory M --json`, a process of its own, under /usr/bin/time for its peak RSS):
 *
 *  - classify: pipelines/classify.json (outliers → ground → hag → objects, file in, LAS out); the whole plan is
 *    the seed's "surface categories" (0.10 B points/hour on 8 cores), its `objects` node alone is
 *    building/vegetation;
 *  - ground: the ground node alone (readers.las → filters.ground → writers.las), next to PDAL's filters.smrf
 *    (0.87 M points/s on a 1.1 km² metric tile, 1 m cells) and filters.pmf (1.23 M/s), and, on the US-feet
 *    tile, next to SMRF's 88 s and 3.8 GB for 2.75 M points;
 *  - noise: pipelines/outliers.json, next to the seed's noise filtering (1.26 B points/hour);
 *  - change detection: tests/bench/analyses-change.ts (H3's part: `changeRows`), next to the seed's 1.42 B
 *    points/hour.
 *
 * Inputs: a generated 10 M-point scene (`vantage generate --points 10M`, cached in .tmp/cache), the largest real
 * file (pdal/las_with_several_extra_byte_bloc.laz, 697 k points) and a US-feet tile of 2.75 M points (25 shifted
 * copies of pdal/autzen_trim.las, NAD83 / Oregon in international feet... as its CRS says; cached too).
 *
 * Options: BENCH_POINTS (scene size, default 10M), BENCH_MEMORY (--memory of every run, default 1G),
 * BENCH_ONLY (comma list of cases: classify, ground, noise, change), BENCH_INPUTS (comma list: scene, real, feet).
 * PDAL is not installed here: its figures are the issue's.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { REPO_ROOT, sharedData } from '../data.ts';
import { writeShiftedCopies } from './copies.ts';

const SCENE_POINTS = process.env.BENCH_POINTS ?? '10M';
const MEMORY = process.env.BENCH_MEMORY ?? '1G';
const ONLY = new Set((process.env.BENCH_ONLY ?? 'classify,ground,noise,change').split(','));
const INPUTS = new Set((process.env.BENCH_INPUTS ?? 'scene,real,feet').split(','));
const cacheDir = path.join(REPO_ROOT, '.tmp', 'cache');
const workDir = path.join(REPO_ROOT, '.tmp', 'bench', 'analyses');
fs.mkdirSync(cacheDir, { recursive: true });
fs.mkdirSync(workDir, { recursive: true });
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

/** Points per second of a figure given in billions of points per hour. */
const perHour = (billions: number) => (billions * 1e9) / 3600;
export const REFERENCES = {
  surface: { label: 'seed surface categories (8 cores)', pointsPerSecond: perHour(0.10) },
  change: { label: 'seed change detection (8 cores)', pointsPerSecond: perHour(1.42) },
  noise: { label: 'seed noise filtering (8 cores)', pointsPerSecond: perHour(1.26) },
  smrf: { label: 'PDAL filters.smrf (metric tile, 1 m cells)', pointsPerSecond: 0.87e6 },
  pmf: { label: 'PDAL filters.pmf', pointsPerSecond: 1.23e6 },
  smrfFeet: { label: 'PDAL filters.smrf, 2.75 M points in US feet: 88 s, 3.8 GB', pointsPerSecond: 2.75e6 / 88, peakRssMiB: 3.8 * 1024 },
} as const;

/** One measured case, as the table prints it; change-detection rows (analyses-change.ts) use the same shape. */
export interface BenchRow {
  case: string;
  input: string;
  points: number;
  seconds: number;
  /** Peak resident memory of the process (MiB); NaN when not measured. */
  peakRssMiB: number;
  /** The figures this case is compared with. */
  refs: { label: string; pointsPerSecond: number; peakRssMiB?: number }[];
  note?: string;
}

export interface RunResult { summary: any; seconds: number; peakRssMiB: number } // eslint-disable-line @typescript-eslint/no-explicit-any

/** `vantage run plan --json --memory M` with its peak RSS (GNU time's %M, KiB). */
export function runPlan(plan: string, sets: string[], memory = MEMORY): RunResult {
  const rssFile = path.join(workDir, `rss-${process.pid}.txt`);
  const args = ['-f', '%M', '-o', rssFile, process.execPath, cli, 'run', plan, '--json', '--memory', memory, ...sets.flatMap((s) => ['--set', s])];
  const t0 = performance.now();
  const out = execFileSync('/usr/bin/time', args, { cwd: REPO_ROOT, encoding: 'utf8', maxBuffer: 1 << 28, stdio: ['ignore', 'pipe', 'inherit'] });
  const seconds = (performance.now() - t0) / 1000;
  const rss = Number(fs.readFileSync(rssFile, 'utf8').trim().split('\n').pop());
  fs.rmSync(rssFile, { force: true });
  return { summary: JSON.parse(out), seconds, peakRssMiB: rss / 1024 };
}

function vantage(args: string[]): void {
  execFileSync(process.execPath, [cli, ...args], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'inherit'] });
}

async function inputs(): Promise<{ label: string; file: string; feet?: boolean }[]> {
  const list: { label: string; file: string; feet?: boolean }[] = [];
  if (INPUTS.has('scene')) {
    const scene = path.join(cacheDir, `scene-${SCENE_POINTS}.laz`);
    if (!fs.existsSync(scene)) {
      console.error(`generating a ${SCENE_POINTS}-point scene into ${scene} …`);
      vantage(['generate', '--points', SCENE_POINTS, '--out', scene]);
    }
    list.push({ label: `generated ${SCENE_POINTS}`, file: scene });
  }
  if (INPUTS.has('real')) list.push({ label: 'las_with_several_extra_byte_bloc.laz', file: sharedData('pdal/las_with_several_extra_byte_bloc.laz') });
  if (INPUTS.has('feet')) {
    const feet = path.join(cacheDir, 'autzen-x25-feet.las');
    await writeShiftedCopies(sharedData('pdal/autzen_trim.las'), feet, 25);
    list.push({ label: 'autzen_trim ×25 (US feet)', file: feet, feet: true });
  }
  return list;
}

/** A plan of the ground node alone between a file reader and a file writer. */
function groundPlan(): string {
  const file = path.join(workDir, 'ground-only.json');
  fs.writeFileSync(file, JSON.stringify({
    name: 'ground only',
    nodes: [{ id: 'read', type: 'readers.las' }, { id: 'ground', type: 'filters.ground' }, { id: 'write', type: 'writers.las' }],
    connections: [{ from: 'read', to: 'ground' }, { from: 'ground', to: 'write' }],
  }));
  return file;
}

const nodeOf = (r: RunResult, id: string) => (r.summary.nodes as { id: string; busyMs: number; pointsIn: number }[]).find((n) => n.id === id)!;

async function main(): Promise<void> {
  const rows: BenchRow[] = [];
  const out = path.join(workDir, 'out.las');
  for (const { label, file, feet } of await inputs()) {
    const io = [`read.path=${file}`, `write.path=${out}`];
    if (ONLY.has('classify')) {
      console.error(`classify.json on ${label} …`);
      const r = runPlan('pipelines/classify.json', io);
      const n = r.summary.results.read.points as number;
      rows.push({ case: 'classify plan (surface categories)', input: label, points: n, seconds: r.summary.elapsedMs / 1000, peakRssMiB: r.peakRssMiB, refs: [REFERENCES.surface], note: `command ${r.seconds.toFixed(1)} s` });
      const g = nodeOf(r, 'ground'), o = nodeOf(r, 'objects'), h = nodeOf(r, 'hag');
      rows.push({ case: '  ground node (in the plan)', input: label, points: n, seconds: g.busyMs / 1000, peakRssMiB: NaN, refs: feet ? [REFERENCES.smrfFeet] : [REFERENCES.smrf, REFERENCES.pmf] });
      rows.push({ case: '  hag node (in the plan)', input: label, points: n, seconds: h.busyMs / 1000, peakRssMiB: NaN, refs: [] });
      rows.push({ case: '  objects node: building/vegetation', input: label, points: n, seconds: o.busyMs / 1000, peakRssMiB: NaN, refs: [REFERENCES.surface] });
    }
    if (ONLY.has('ground')) {
      console.error(`ground alone on ${label} …`);
      const r = runPlan(groundPlan(), io);
      const n = r.summary.results.read.points as number;
      rows.push({ case: 'ground alone (read → ground → write)', input: label, points: n, seconds: r.summary.elapsedMs / 1000, peakRssMiB: r.peakRssMiB, refs: feet ? [REFERENCES.smrfFeet] : [REFERENCES.smrf, REFERENCES.pmf], note: `node ${(nodeOf(r, 'ground').busyMs / 1000).toFixed(2)} s` });
    }
    if (ONLY.has('noise')) {
      console.error(`outliers.json on ${label} …`);
      const r = runPlan('pipelines/outliers.json', io);
      const n = r.summary.results.read.points as number;
      rows.push({ case: 'noise: outliers.json', input: label, points: n, seconds: r.summary.elapsedMs / 1000, peakRssMiB: r.peakRssMiB, refs: [REFERENCES.noise] });
    }
  }
  fs.rmSync(out, { force: true });
  if (ONLY.has('change')) {
    // H3's part: M3C2 / C2C on the generated two-epoch scene and the real pair (same row shape).
    const change = path.join(import.meta.dirname, 'analyses-change.ts');
    if (fs.existsSync(change)) {
      const mod = await import(change) as { changeRows(ctx: { cacheDir: string; workDir: string; memory: string; scenePoints: string; runPlan: typeof runPlan; refs: typeof REFERENCES }): Promise<BenchRow[]> };
      rows.push(...await mod.changeRows({ cacheDir, workDir, memory: MEMORY, scenePoints: SCENE_POINTS, runPlan, refs: REFERENCES }));
    } else {
      console.error('change detection: tests/bench/analyses-change.ts is not there yet; skipped');
    }
  }
  print(rows);
}

function print(rows: BenchRow[]): void {
  const cpu = os.cpus()[0]?.model ?? 'unknown CPU';
  console.log(`\nmachine: ${os.cpus().length} × ${cpu}, ${(os.totalmem() / 2 ** 30).toFixed(0)} GiB RAM, Node ${process.version}; load average ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}; --memory ${MEMORY}`);
  const head = ['case', 'input', 'points', 'seconds', 'M pts/s', 'B pts/hour', 'peak RSS MiB', 'vs reference (ratio = Vantage / reference)'];
  const body = rows.map((r) => {
    const pps = r.points / r.seconds;
    const vs = r.refs.map((ref) => `${(pps / ref.pointsPerSecond).toFixed(2)}× ${ref.label}${ref.peakRssMiB && Number.isFinite(r.peakRssMiB) ? `; RSS ${(r.peakRssMiB / ref.peakRssMiB).toFixed(2)}×` : ''}`).join('; ');
    return [r.case, r.input, r.points.toLocaleString('en-US'), r.seconds.toFixed(2), (pps / 1e6).toFixed(3), ((pps * 3600) / 1e9).toFixed(2), Number.isFinite(r.peakRssMiB) ? r.peakRssMiB.toFixed(0) : '-', `${vs}${r.note ? ` (${r.note})` : ''}`];
  });
  const w = head.map((h, i) => Math.max(h.length, ...body.map((b) => b[i].length)));
  for (const line of [head, ...body]) console.log(line.map((c, i) => (i >= 2 && i <= 6 ? c.padStart(w[i]) : c.padEnd(w[i]))).join('  ').trimEnd());
  console.log('\nreferences: ' + Object.values(REFERENCES).map((r) => `${r.label} = ${(r.pointsPerSecond / 1e6).toFixed(3)} M pts/s`).join('; '));
}

if (import.meta.url === `file://${process.argv[1]}`) await main();
