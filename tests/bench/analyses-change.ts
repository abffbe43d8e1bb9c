/**
 * The change-detection part of `npm run bench:analyses` (called by analyses.bench.ts as `changeRows`):
 *
 *  - pipelines/change-detection.json (two readers → m3c2 → regions → writers.las) on a generated two-epoch scene
 *    (`vantage generate --epochs 2`, cached) and on the real Autzen pair (shared/data/change), next to the seed's
 *    change detection (1.42 B points/hour on 8 cores);
 *  - the M3C2 node's core points per second of its compute phase, next to py4dgeo's 50–60 k core points/s;
 *  - filters.c2c (exact nearest neighbour) in a plan of its own, and CloudCompare's C2C on the same two files
 *    when CloudCompare is installed (`CloudCompare -SILENT -O a -O b -C2C_DIST`, timed here), next to the
 *    issue's 0.73 M points/s.
 *
 * Only this part: `BENCH_ONLY=change npm run bench:analyses` (BENCH_POINTS, BENCH_MEMORY as for the whole bench).
 */
import { execFileSync, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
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

/** CloudCompare's C2C on the two files, timed (undefined when it is not installed or fails). */
function cloudCompareC2C(a: string, b: string, workDir: string): number | undefined {
  const which = spawnSync('which', ['CloudCompare'], { encoding: 'utf8' });
  if (which.status !== 0) return undefined;
  // CloudCompare writes its result beside the compared cloud: work on copies in the bench folder.
  const ca = path.join(workDir, 'cc-a.las'), cb = path.join(workDir, 'cc-b.las');
  fs.copyFileSync(a, ca);
  fs.copyFileSync(b, cb);
  const t0 = performance.now();
  const r = spawnSync('CloudCompare', ['-SILENT', '-AUTO_SAVE', 'OFF', '-O', ca, '-O', cb, '-C2C_DIST'], { encoding: 'utf8', timeout: 1_800_000, env: { ...process.env, QT_QPA_PLATFORM: 'offscreen' } });
  const s = (performance.now() - t0) / 1000;
  for (const f of [ca, cb]) fs.rmSync(f, { force: true });
  return r.status === 0 ? s : undefined;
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
    const cc = cloudCompareC2C(e1, e2, ctx.workDir);
    if (cc !== undefined) rows.push({ case: 'CloudCompare C2C, timed here (load + compute)', input: name, points: cr.points, seconds: cc, peakRssMiB: NaN, refs: [CC_C2C] });
  }
  return rows;
}
