/**
 * The change-detection part of `npm run bench:analyses` (called by analyses.bench.ts as `changeRows`):
 *
 *  - pipelines/change-detection.json (two readers → m3c2 → regions → writers.las) on a generated two-epoch scene
 *    (`vantage generate --epochs 2`, cached) and on the real Autzen pair (shared/data/change), next to the seed's
 *    change detection (1.42 B points/hour on 8 cores);
 *  - the M3C2 node's core points per second of its compute phase, next to py4dgeo's 50–60 k core points/s;
 *  - filters.c2c (exact nearest neighbour) in a plan of its own, and CloudCompare's C2C on the same two epochs
 *    when CloudCompare is installed (apt `cloudcompare`; `CloudCompare -SILENT -O a -O b -C2C_DIST` on ASCII
 *    copies, since Debian's build reads no LAS), in the same run, next to the 0.73 M points/s.
 *
 * Only this part: `BENCH_ONLY=change npm run bench:analyses` (BENCH_POINTS, BENCH_MEMORY as for the whole bench).
 */
import { execFileSync, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { openPointFile } from '@vantage/las';
import { REPO_ROOT, sharedData } from '../data.ts';
import type { BenchRow, REFERENCES, RunResult } from './analyses.bench.ts';

export interface ChangeContext {
  cacheDir: string;
  workDir: string;
  memory: string;
  scenePoints: string;
  runPlan(plan: string, sets: string[], memory?: string): RunResult;
  refs: typeof REFERENCES;
}

const PY4DGEO = { label: 'py4dgeo M3C2 (core points/s)', pointsPerSecond: 55_000 };
const CC_C2C = { label: 'CloudCompare C2C (issue figure)', pointsPerSecond: 0.73e6 };
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const PLAN = path.join(REPO_ROOT, 'pipelines/change-detection.json');

/** A plan of filters.c2c between two files (the "optionally to a local plane" is model: plane). */
function c2cPlan(workDir: string): string {
  const file = path.join(workDir, 'c2c.json');
  fs.writeFileSync(file, JSON.stringify({
    name: 'C2C', nodes: [
      { id: 'before', type: 'readers.las', options: {} }, { id: 'after', type: 'readers.las', options: {} },
      { id: 'c2c', type: 'filters.c2c', options: {} }, { id: 'write', type: 'writers.las', options: {} },
    ],
    connections: [{ from: 'before', to: 'c2c.before' }, { from: 'after', to: 'c2c.after' }, { from: 'c2c', to: 'write' }],
  }));
  return file;
}

/** The two epochs of a generated scene, made once per size. */
function sceneEpochs(cacheDir: string, points: string): [string, string] {
  const base = path.join(cacheDir, `change-${points}.las`);
  const files = [1, 2].map((e) => base.replace(/\.las$/, `-epoch${e}.las`)) as [string, string];
  if (!files.every((f) => fs.existsSync(f))) execFileSync(process.execPath, [cli, 'generate', '--points', points, '--epochs', '2', '--out', base], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'inherit'] });
  return files;
}

/** A LAS file as an ASCII "x y z" cloud (relative to `origin`): Debian's CloudCompare reads no LAS. */
async function asciiCopy(file: string, out: string, origin: [number, number]): Promise<void> {
  const r = await openPointFile(file);
  const h = r.header;
  const fd = fs.openSync(out, 'w');
  try {
    for await (const c of r.chunks({ maxPoints: 200_000 })) {
      let text = '';
      for (let i = 0; i < c.count; i++) {
        text += `${(c.X[i] * h.scale[0] + h.offset[0] - origin[0]).toFixed(3)} ${(c.Y[i] * h.scale[1] + h.offset[1] - origin[1]).toFixed(3)} ${(c.Z[i] * h.scale[2] + h.offset[2]).toFixed(3)}\n`;
      }
      fs.writeSync(fd, text);
    }
  } finally {
    fs.closeSync(fd);
    await r.close();
  }
}

/**
 * CloudCompare's C2C of `b` to `a`, in this run (so under the same load): total seconds and the seconds
 * of its distance computation as it reports them; undefined when CloudCompare is not installed or fails.
 */
async function cloudCompareC2C(a: string, b: string, workDir: string): Promise<{ total: number; compute: number } | undefined> {
  if (spawnSync('which', ['CloudCompare'], { encoding: 'utf8' }).status !== 0) return undefined;
  const first = await openPointFile(a);
  const origin: [number, number] = [Math.floor(first.header.min[0]), Math.floor(first.header.min[1])];
  await first.close();
  const ca = path.join(workDir, 'cc-a.asc'), cb = path.join(workDir, 'cc-b.asc');
  await asciiCopy(a, ca, origin);
  await asciiCopy(b, cb, origin);
  const t0 = performance.now();
  // -O a -O b -C2C_DIST: distances of the first cloud's points to the second (the reference), as filters.c2c.
  const r = spawnSync('CloudCompare', ['-SILENT', '-AUTO_SAVE', 'OFF', '-O', ca, '-O', cb, '-C2C_DIST'], { encoding: 'utf8', maxBuffer: 1 << 28, timeout: 1_800_000, env: { ...process.env, QT_QPA_PLATFORM: 'offscreen' } });
  const total = (performance.now() - t0) / 1000;
  for (const f of [ca, cb]) fs.rmSync(f, { force: true });
  const times = [...(r.stdout ?? '').matchAll(/\[(computeApproxDistances|ComputeDistances)\] Time: ([\d.]+) s/g)].map((m) => Number(m[2]));
  return r.status === 0 && times.length ? { total, compute: times.reduce((x, y) => x + y, 0) } : undefined;
}

export async function changeRows(ctx: ChangeContext): Promise<BenchRow[]> {
  const rows: BenchRow[] = [];
  const inputs: { name: string; files: [string, string] }[] = [
    { name: `generated ${ctx.scenePoints} (2 epochs)`, files: sceneEpochs(ctx.cacheDir, ctx.scenePoints) },
    { name: 'autzen-bmx 2010/2023 (real)', files: [sharedData('change/autzen-bmx-2010.las'), sharedData('change/autzen-bmx-2023.las')] },
  ];
  const c2c = c2cPlan(ctx.workDir);
  for (const { name, files: [e1, e2] } of inputs) {
    const out = path.join(ctx.workDir, 'change.las');
    const r = ctx.runPlan(PLAN, [`before.path=${e1}`, `after.path=${e2}`, `write.path=${out}`]);
    const m = r.summary.results.m3c2;
    const points = m.points as number;
    rows.push({
      case: 'change detection (change-detection.json: M3C2 + regions)', input: name, points, seconds: r.seconds, peakRssMiB: r.peakRssMiB,
      refs: [ctx.refs.change], note: `${m.points} + ${m.afterPoints} points read, ${r.summary.results.regions.regions} regions`,
    });
    const computeS = (m.ms.compute as number) / 1000;
    rows.push({
      case: 'M3C2 core points (compute phase of filters.m3c2)', input: name, points: m.cores, seconds: computeS, peakRssMiB: NaN,
      refs: [PY4DGEO], note: `R ${(+m.parameters.cylinderRadius).toFixed(2)}, H ${(+m.parameters.halfLength).toFixed(1)}, phases ${JSON.stringify(m.ms)}`,
    });
    const c = ctx.runPlan(c2c, [`before.path=${e1}`, `after.path=${e2}`, `write.path=${path.join(ctx.workDir, 'c2c.las')}`]);
    const cr = c.summary.results.c2c;
    rows.push({
      case: 'C2C (filters.c2c plan, exact nearest neighbour)', input: name, points: cr.points, seconds: c.seconds, peakRssMiB: c.peakRssMiB,
      refs: [CC_C2C], note: `compute phase ${(cr.computeMs / 1000).toFixed(2)} s = ${Math.round(cr.points / Math.max(1e-3, cr.computeMs / 1000)).toLocaleString('en-US')} points/s`,
    });
    const cc = await cloudCompareC2C(e1, e2, ctx.workDir);
    if (cc) {
      rows.push({
        case: 'CloudCompare C2C, this run (its distance computation)', input: name, points: cr.points, seconds: cc.compute, peakRssMiB: NaN, refs: [CC_C2C],
        note: `ASCII load + compute ${cc.total.toFixed(2)} s; filters.c2c compute / CloudCompare compute = ${(cr.computeMs / 1000 / Math.max(1e-3, cc.compute)).toFixed(2)}`,
      });
    }
  }
  return rows;
}
