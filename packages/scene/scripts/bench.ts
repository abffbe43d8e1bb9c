import { generateScene } from '../src/index.ts';
const N = Number(process.argv[2] ?? 2_000_000);
for (let rep = 0; rep < 2; rep++) {
  const t0 = performance.now(); const c0 = process.cpuUsage();
  let n = 0;
  for (const c of generateScene({ points: N, seed: rep + 1 })) n += c.count;
  const dt = (performance.now() - t0) / 1000; const cu = process.cpuUsage(c0); const cpu = (cu.user + cu.system) / 1e6;
  console.log(`N=${n} wall ${dt.toFixed(2)}s (${(n / dt / 1e6).toFixed(2)} M/s)  cpu ${cpu.toFixed(2)}s (${(n / cpu / 1e6).toFixed(2)} M/s)`);
}
