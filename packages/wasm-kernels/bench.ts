/**
 * WASM vs TS-reference timings (single thread).
 *   npm run build:wasm && npx tsx packages/wasm-kernels/bench.ts [--reps 3]
 * "wasm" times are end-to-end through the typed wrappers (copying inputs into
 * and results out of wasm memory); "wasm raw" is the kernel call alone on data
 * already in wasm memory.
 */
import { loadKernel } from './src/index.ts';
import * as reference from './test/reference.ts';
import { rng } from '../../tests/random.ts';

const repsArg = process.argv.indexOf('--reps');
const REPS = repsArg > 0 ? Number(process.argv[repsArg + 1]) : 3;


/** Median wall time in ms over REPS runs (after one warm-up run). */
function time<R>(fn: () => R): { ms: number; result: R } {
  let result = fn();
  const t: number[] = [];
  for (let r = 0; r < REPS; r++) {
    const t0 = performance.now();
    result = fn();
    t.push(performance.now() - t0);
  }
  t.sort((a, b) => a - b);
  return { ms: t[Math.floor(t.length / 2)], result };
}

function row(name: string, wasm: number, raw: number | undefined, ts: number, same: boolean): void {
  const f = (v: number) => `${v.toFixed(1).padStart(9)} ms`;
  console.log(`${name.padEnd(40)} wasm ${f(wasm)}  wasm raw ${raw === undefined ? '        -   ' : f(raw)}  ts ${f(ts)}  ts/wasm ${(ts / wasm).toFixed(1).padStart(5)}x  ${same ? 'identical' : 'MISMATCH'}`);
}

const knn = await loadKernel('knn');
const rand = rng(42);

// ---- sor mean distances: 1M uniform points in a unit cube, k = 8
{
  const N = 1_000_000;
  const xyz = new Float32Array(3 * N);
  for (let i = 0; i < xyz.length; i++) xyz[i] = rand();
  const w = time(() => knn.sorMeanDistances(xyz, 8));
  const t = time(() => reference.sorMeanDistances(xyz, 8));
  let maxRel = 0;
  for (let i = 0; i < N; i++) maxRel = Math.max(maxRel, Math.abs(w.result[i] - t.result[i]) / t.result[i]);
  row(`sor_mean_distances k=8, ${N / 1e6} M`, w.ms, undefined, t.ms, maxRel < 1e-5);
  console.log(`  (sor max relative difference wasm vs ts: ${maxRel.toExponential(2)})`);
}
console.log(`node ${process.version}, median of ${REPS} runs after 1 warm-up`);
