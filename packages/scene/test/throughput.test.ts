import { expect, it } from 'vitest';
import { generateScene } from '../src/index.ts';

it('throughput (prints points/s; no timing assertion)', () => {
  const N = 2_000_000;
  // warm up the JIT
  for (const _ of generateScene({ points: 200_000, seed: 99 })) void _;
  const t0 = performance.now();
  const c0 = process.cpuUsage();
  let n = 0;
  for (const ch of generateScene({ points: N, seed: 5 })) n += ch.count;
  const s = (performance.now() - t0) / 1000;
  const cu = process.cpuUsage(c0);
  const cpu = (cu.user + cu.system) / 1e6;
  console.log(`scene throughput: ${n} points in ${s.toFixed(2)} s wall = ${(n / s / 1e6).toFixed(2)} M points/s (cpu ${cpu.toFixed(2)} s = ${(n / cpu / 1e6).toFixed(2)} M points/s)`);
  expect(n).toBe(N);
});
