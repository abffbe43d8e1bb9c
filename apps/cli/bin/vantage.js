#!/usr/bin/env node
// The CLI is TypeScript run through tsx, so the same sources serve the CLI, tests and workers.
import { spawnSync } from 'node:child_process';
import { register } from 'tsx/esm/api';

// glibc serves big allocations with fresh mmap pages; faulting them in from several worker threads at
// once serialises the threads on the kernel's mm lock (measured: 8x slower with two workers). Keeping
// blocks up to 32 MiB on the heap lets freed memory be reused. The setting must exist at process start.
// V8's background optimising compiler starves when ingest keeps both cores busy (hot loops then run
// unoptimised; ingest measured 19-25 % slower): optimise on the thread that runs the code instead.
if (!process.env.MALLOC_MMAP_THRESHOLD_ && process.platform === 'linux') {
  const r = spawnSync(process.execPath, [...process.execArgv, '--no-concurrent-recompilation', ...process.argv.slice(1)], {
    stdio: 'inherit',
    env: {
      ...process.env, MALLOC_MMAP_THRESHOLD_: String(32 * 2 ** 20), MALLOC_TRIM_THRESHOLD_: String(256 * 2 ** 20),
      VANTAGE_PARENT_PID: String(process.pid),
    },
  });
  process.exit(r.status ?? (r.signal ? 128 : 1));
}
// If the launcher above is killed outright, do not live on as an orphan.
if (process.env.VANTAGE_PARENT_PID === String(process.ppid)) {
  const parent = process.ppid;
  setInterval(() => { if (process.ppid !== parent) process.exit(137); }, 250).unref();
}
register();
const { main } = await import('../src/main.ts');
process.exitCode = await main(process.argv);
