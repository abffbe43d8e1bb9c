/**
 * WASM vs TS-reference timings (single thread).
 *   npm run build:wasm && npx tsx packages/wasm-kernels/bench.ts [--reps 3]
 * "wasm" times are end-to-end through the typed wrappers (copying inputs into
 * and results out of wasm memory); "wasm raw" is the kernel call alone on data
 * already in wasm memory.
 */
import { loadKernel, reference } from './src/index.ts';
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

const lod = await loadKernel('lod');
const knn = await loadKernel('knn');
const rand = rng(42);

// ---- morton + sort and grid subsample: 2M uniform points, LAS-like int32 coordinates
{
  const N = 2_000_000;
  const SPAN = 1 << 24; // e.g. 167 km at 1 cm scale
  const x = new Int32Array(N), y = new Int32Array(N), z = new Int32Array(N);
  for (let i = 0; i < N; i++) {
    x[i] = Math.floor(rand() * SPAN) - (SPAN >> 1);
    y[i] = Math.floor(rand() * SPAN) - (SPAN >> 1);
    z[i] = Math.floor(rand() * SPAN) - (SPAN >> 1);
  }
  const min = [-(SPAN >> 1), -(SPAN >> 1), -(SPAN >> 1)] as const;
  const shift = 3; // 24-bit span -> 21 bits per axis

  const w = time(() => lod.mortonOrder(x, y, z, min, shift));
  const t = time(() => reference.mortonOrder(x, y, z, min, shift));
  // raw: data already in wasm memory
  const raw = lod.heap.scoped((s) => {
    const hx = s.allocFrom(x), hy = s.allocFrom(y), hz = s.allocFrom(z);
    const codes = s.alloc(BigUint64Array, N), perm = s.alloc(Uint32Array, N);
    return time(() => {
      lod.raw.morton_codes(hx.ptr, hy.ptr, hz.ptr, N, min[0], min[1], min[2], shift, codes.ptr);
      lod.raw.sort_by_key_u64(codes.ptr, perm.ptr, N);
    }).ms;
  });
  row(`morton+sort, ${N / 1e6} M points`, w.ms, raw, t.ms, w.result.every((v, i) => v === t.result[i]));

  const box = { min, max: [SPAN >> 1, SPAN >> 1, SPAN >> 1] as const };
  for (const cells of [128, 512]) {
    const gw = time(() => lod.gridSubsample(x, y, z, N, box, cells));
    const gt = time(() => reference.gridSubsample(x, y, z, N, box, cells));
    const graw = lod.heap.scoped((s) => {
      const hx = s.allocFrom(x), hy = s.allocFrom(y), hz = s.allocFrom(z);
      const flags = s.alloc(Uint8Array, N);
      const cs = reference.gridCellSizes(box, cells);
      return time(() => lod.raw.grid_subsample(hx.ptr, hy.ptr, hz.ptr, N, min[0], min[1], min[2], cs[0], cs[1], cs[2], cells, flags.ptr)).ms;
    });
    const sel = gw.result.reduce((s, v) => s + v, 0);
    row(`grid_subsample ${cells}^3, ${N / 1e6} M (${(sel / 1e3).toFixed(0)}k sel)`, gw.ms, graw, gt.ms, gw.result.every((v, i) => v === gt.result[i]));
  }
}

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
