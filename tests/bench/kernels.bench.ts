/**
 * npm run bench:kernels — statistical outlier removal (k 8, 2 sigma) on 1 M uniformly random points.
 *
 * Measured in one run, on the same points:
 *  1. pcl.js (PCL 1.13 compiled to wasm) StatisticalOutlierRemoval::filter(), single thread: the reference;
 *  2. the knn.wasm kernel alone (knnMeanDistances + SorStatistics), single thread;
 *  3. the full file pipeline pipelines/outliers.json on a LAZ file (parallel LAZ decode, SOR on both cores,
 *     LAS written with outliers as class 7) on a running engine, as the server runs jobs (best and median of
 *     3 after a warm-up run), and once through the CLI cold (process start, worker boot and JIT included);
 *  4. the dataset pipeline through the CLI: readers.dataset → filters.outliers (flag) → writers.attributes
 *     (a layer of the dataset ingested from the same file; the ingest itself is not timed).
 * Every Vantage variant must flag exactly the points PCL removes. Targets (issue 4), judged on the median
 * engine run: pipeline ≥ 3× faster than pcl.js alone and ≥ 1.26 B points/hour (350 k points/s).
 *
 * Options: BENCH_POINTS (default 1000000), BENCH_SEED.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createPointWriter, openPointFile } from '@vantage/las';
import { Engine, applySettings, builtinRegistry } from '@vantage/pipeline';
import { loadKernel, SorStatistics } from '@vantage/wasm-kernels';
import { loadPcl, makeCloud, pclSor } from '../../packages/wasm-kernels/test/pcljs.ts';
import { readXyz } from '../../packages/wasm-kernels/test/lidar.ts';
import { REPO_ROOT } from '../data.ts';
import { rng } from '../random.ts';

const N = Number(process.env.BENCH_POINTS ?? 1_000_000);
const SEED = Number(process.env.BENCH_SEED ?? 42);
const dir = path.join(REPO_ROOT, '.tmp', 'bench', 'kernels');
fs.mkdirSync(dir, { recursive: true });
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const laz = path.join(dir, `uniform-${N}-${SEED}.laz`);

/** N points uniform in a 100 m cube (mm precision), PDRF 6, class 1. */
async function makeInput(): Promise<void> {
  if (fs.existsSync(laz)) return;
  const r = rng(SEED);
  const w = await createPointWriter(laz, { pointFormat: 6, scale: [0.001, 0.001, 0.001], offset: [0, 0, 0] });
  const step = 100_000;
  for (let s = 0; s < N; s += step) {
    const count = Math.min(step, N - s);
    const X = new Int32Array(count), Y = new Int32Array(count), Z = new Int32Array(count);
    for (let i = 0; i < count; i++) { X[i] = Math.floor(r() * 100_000); Y[i] = Math.floor(r() * 100_000); Z[i] = Math.floor(r() * 100_000); }
    const classification = new Uint8Array(count).fill(1), intensity = new Uint16Array(count).map((_, i) => (s + i) & 0xffff);
    await w.writeChunk({ count, X, Y, Z, attributes: { classification, intensity } });
  }
  await w.close();
}

function cliJson(args: string[]): { json: any; seconds: number } { // eslint-disable-line @typescript-eslint/no-explicit-any
  const t0 = performance.now();
  const out = execFileSync(process.execPath, [cli, ...args, '--json'], { encoding: 'utf8', maxBuffer: 1 << 26, stdio: ['ignore', 'pipe', 'inherit'] });
  return { json: JSON.parse(out), seconds: (performance.now() - t0) / 1000 };
}

async function countClass(file: string, cls: number): Promise<number> {
  const r = await openPointFile(file);
  let n = 0;
  for await (const c of r.chunks()) { const k = c.attributes.classification; for (let i = 0; i < c.count; i++) if (k[i] === cls) n++; }
  await r.close();
  return n;
}

const fmt = (n: number) => Math.round(n).toLocaleString('en-US');

async function main(): Promise<void> {
  await makeInput();
  console.log(`bench:kernels — SOR k 8, 2 sigma on ${fmt(N)} uniform random points; ${os.cpus().length} cores, ${os.cpus()[0]?.model ?? '?'}; node ${process.version}`);
  const xyz = await readXyz(laz, [0, 0, 0]);

  // 1. pcl.js (best of 2)
  const pcl = await loadPcl();
  const t0 = performance.now();
  const cloud = makeCloud(pcl, xyz);
  const buildMs = performance.now() - t0;
  const refs = [pclSor(pcl, cloud, 8, 2), pclSor(pcl, cloud, 8, 2)];
  cloud.manager.delete();
  const ref = refs[0];
  const pclS = Math.min(...refs.map((r) => r.ms)) / 1000;
  console.log(`pcl.js SOR filter(): ${refs.map((r) => (r.ms / 1000).toFixed(2)).join(' s, ')} s (cloud build ${(buildMs / 1000).toFixed(2)} s not counted), ${fmt(ref.removed.length)} outliers`);

  // 2. kernel alone (best of 2)
  const knn = await loadKernel('knn');
  let kernelS = Infinity, ours: number[] = [];
  for (let r = 0; r < 2; r++) {
    const t1 = performance.now();
    const { mean } = knn.knnMeanDistances(xyz, N, 8);
    const thr = new SorStatistics().add(mean).threshold(2);
    ours = SorStatistics.outliers(mean, thr.threshold);
    kernelS = Math.min(kernelS, (performance.now() - t1) / 1000);
  }
  const same = ours.length === ref.removed.length && ours.every((v, i) => v === ref.removed[i]);
  console.log(`vantage kernel, 1 thread: ${kernelS.toFixed(2)} s, ${fmt(ours.length)} outliers, identical to PCL: ${same}`);

  // 3. the file pipeline in this process on a running engine (as the server runs it): one warm-up run, then 3
  const outLas = path.join(dir, 'out.las');
  const settings = [`read.path=${laz}`, `write.path=${outLas}`, 'outliers.origin=[0,0,0]'];
  const plan0 = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'pipelines/outliers.json'), 'utf8'));
  const engine = new Engine({ registry: builtinRegistry() });
  const runs: number[] = [];
  let classified = 0, fileOutliers = 0;
  for (let r = 0; r < 4; r++) {
    const s = await engine.start(applySettings(plan0, settings)).done;
    if (r > 0) runs.push(s.elapsedMs / 1000);
    fileOutliers = (s.results.outliers as { outliers: number }).outliers;
  }
  await engine.close();
  classified = await countClass(outLas, 7);
  const sorted = [...runs].sort((a, b) => a - b);
  const warmS = sorted[0], warmMedian = sorted[1];
  console.log(`vantage engine, pipelines/outliers.json (LAZ in, SOR on 2 cores, LAS out): ${runs.map((v) => v.toFixed(2)).join(' s, ')} s, ${fmt(classified)} class 7`);

  // 3b. the same through the CLI, cold: process start, worker boot and JIT warm-up included
  const file = cliJson(['run', 'pipelines/outliers.json', ...settings.flatMap((x) => ['--set', x])]);
  fs.rmSync(outLas, { force: true });
  console.log(`vantage run pipelines/outliers.json (CLI, cold): ${file.seconds.toFixed(2)} s wall (engine ${(file.json.elapsedMs / 1000).toFixed(2)} s)`);

  // 4. dataset pipeline: a layer of the ingested dataset
  const store = path.join(dir, 'store');
  fs.rmSync(store, { recursive: true, force: true });
  cliJson(['ingest', laz, '--into', store, '--dataset', 'uniform']);
  const plan = path.join(dir, 'dataset-outliers.json');
  fs.writeFileSync(plan, JSON.stringify({
    name: 'SOR into a layer',
    nodes: [
      { id: 'read', type: 'readers.dataset', options: { store, dataset: 'uniform' } },
      { id: 'outliers', type: 'filters.outliers', options: { method: 'statistical', k: 8, multiplier: 2, action: 'flag', origin: [0, 0, 0] } },
      { id: 'write', type: 'writers.attributes', options: { store, layer: 'sor' } },
    ],
    connections: [{ from: 'read', to: 'outliers' }, { from: 'outliers', to: 'write' }],
  }));
  const ds = cliJson(['run', plan]);
  const dsRes = ds.json.results.outliers as { outliers: number };
  fs.rmSync(store, { recursive: true, force: true });
  fs.rmSync(outLas, { force: true });
  console.log(`vantage run (dataset → SOR → attribute layer, 2 cores): ${ds.seconds.toFixed(2)} s wall incl. start (engine ${(ds.json.elapsedMs / 1000).toFixed(2)} s), ${fmt(dsRes.outliers)} flagged`);

  const rows: [string, number, boolean][] = [
    ['pcl.js SOR filter() alone, 1 thread (best of 2)', pclS, true],
    ['vantage kernel alone, 1 thread (best of 2)', kernelS, same],
    ['vantage outliers.json LAZ → LAS, engine running (best of 3)', warmS, classified === ref.removed.length && fileOutliers === ref.removed.length],
    ['  same, median of 3', warmMedian, true],
    ['vantage run outliers.json, CLI cold (wall)', file.seconds, (file.json.results.outliers as { outliers: number }).outliers === ref.removed.length],
    ['vantage run dataset → SOR → layer, CLI cold (wall)', ds.seconds, dsRes.outliers === ref.removed.length],
  ];
  console.log('');
  console.log('| variant | seconds | points/s | B points/h | vs pcl.js | outliers = PCL |');
  console.log('|---|---:|---:|---:|---:|---|');
  for (const [name, sec, ok] of rows) {
    console.log(`| ${name} | ${sec.toFixed(2)} | ${fmt(N / sec)} | ${((N / sec) * 3600 / 1e9).toFixed(2)} | ${(pclS / sec).toFixed(2)}× | ${ok ? 'yes' : 'NO'} |`);
  }
  const pipeOk = pclS / warmMedian >= 3 && N / warmMedian >= 350_000;
  console.log(`\ntargets (median engine run): ≥ 3× pcl.js: ${(pclS / warmMedian).toFixed(2)}× ${pclS / warmMedian >= 3 ? 'met' : 'MISSED'}; ≥ 1.26 B points/h: ${((N / warmMedian) * 3600 / 1e9).toFixed(2)} ${N / warmMedian >= 350_000 ? 'met' : 'MISSED'}`);
  if (rows.some((r) => !r[2])) {
    console.error('bench:kernels: a Vantage result differs from PCL');
    process.exitCode = 1;
  } else if (!pipeOk) process.exitCode = 2;
}

await main();
