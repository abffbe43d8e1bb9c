#!/usr/bin/env node
// The CLI runs from its bundle (apps/cli/dist, made by scripts/build.mjs) while no file it was made from
// changed since (the repository's one freshness check, @vantage/workers/fresh); otherwise from the
// TypeScript sources through tsx, so edits take effect at once.
import { spawn } from 'node:child_process';
import os from 'node:os';

/** A command still running this long after a stop signal is killed (it has a shorter deadline of its own). */
const STOP_KILL_MS = 15_000;

// glibc serves big allocations with fresh mmap pages; faulting them in from several worker threads at
// once serialises the threads on the kernel's mm lock (measured: 8x slower with two workers). Keeping
// blocks up to 32 MiB on the heap lets freed memory be reused. Two arenas instead of one per thread, and
// free memory past 32 MiB at a heap's top given back: what one phase of an ingest freed serves the next,
// instead of each thread's high-water mark adding up (peak RSS 270 -> 240 MiB with --memory 192M, same
// speed). The settings must exist at process start.
// V8's background optimising compiler starves when ingest keeps both cores busy (hot loops then run
// unoptimised; ingest measured 19-25 % slower): optimise on the thread that runs the code instead.
if (!process.env.MALLOC_MMAP_THRESHOLD_ && process.platform === 'linux') {
  const child = spawn(process.execPath, [...process.execArgv, '--no-concurrent-recompilation', ...process.argv.slice(1)], {
    stdio: 'inherit',
    env: {
      ...process.env, MALLOC_MMAP_THRESHOLD_: String(32 * 2 ** 20), MALLOC_TRIM_THRESHOLD_: String(32 * 2 ** 20), MALLOC_ARENA_MAX: '2',
      VANTAGE_PARENT_PID: String(process.pid),
    },
  });
  // Stop signals are the command's to handle: forward them. Without this, `kill`, systemd or Docker would
  // end only this launcher (and as PID 1 in a container it would ignore them: the server went on serving).
  // The command winds down within its own deadline; should its event loop be stuck, it is killed.
  let killer;
  for (const sig of ['SIGINT', 'SIGTERM', 'SIGHUP']) {
    process.on(sig, () => {
      if (child.exitCode === null && child.signalCode === null) child.kill(sig);
      killer ??= setTimeout(() => {
        process.stderr.write(`vantage: still running ${STOP_KILL_MS / 1000} s after ${sig}; killed\n`);
        child.kill('SIGKILL');
      }, STOP_KILL_MS);
    });
  }
  child.once('error', (e) => {
    process.stderr.write(`vantage: cannot start ${process.execPath}: ${e.message}\n`);
    process.exit(1);
  });
  child.once('exit', (code, signal) => process.exit(code ?? 128 + (os.constants.signals[signal] ?? 9)));
} else {
  await command();
}

/** The command itself, in the process the launcher above started (or at once where it does not apply). */
async function command() {
  // If the launcher above is killed outright, do not live on as an orphan.
  if (process.env.VANTAGE_PARENT_PID === String(process.ppid)) {
    const parent = process.ppid;
    setInterval(() => { if (process.ppid !== parent) process.exit(137); }, 250).unref();
  }
  const { bundleIsFresh } = await import('@vantage/workers/fresh');
  const main = new URL('../dist/main.mjs', import.meta.url);
  const bundle = !process.env.VANTAGE_CLI_TSX && bundleIsFresh(main) ? main : undefined;
  if (!bundle) (await import('tsx/esm/api')).register();
  const { cli } = await import(bundle ? bundle.href : '../src/main.ts');
  await cli(process.argv);
}
