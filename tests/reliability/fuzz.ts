/**
 * `npm run fuzz [-- --cases 100000 --seed 1 --plans 20000 --api 3000 --workers 2 --timeout 5000]`
 *
 * Mutated LAS/LAZ/COPC files through the reader and `vantage info`, mutated pipeline plans through plan
 * validation, mutated API bodies against an in-process server; then the regression fixtures. Prints counts
 * per outcome class (ok, clean error, crash, hang), per-case times and peak memory; saves each new failing
 * input under tests/fixtures/fuzz/; exits 1 on any crash or hang, or when peak RSS passes --max-rss-mb.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { mib, parseArgs, table } from './args.ts';
import { listFixtures } from './fixtures.ts';
import { runApiCampaign } from './fuzz-api.ts';
import { prepareSeeds, replayFixtures, runFileCampaign, runPlanCampaign, type Tally } from './fuzz-files.ts';
import { CasePool } from './pool.ts';

const o = parseArgs(process.argv.slice(2), {
  cases: 100_000, seed: 1, plans: 20_000, api: 3_000, workers: 2, timeout: 5_000, 'max-rss-mb': 2_048,
  real: true, save: true, fixtures: true, json: '', from: 0, dump: '',
});

const log = (s: string) => process.stderr.write(`${s}\n`);
const t0 = performance.now();
const started = new Date().toISOString();
log(`fuzz: seed ${o.seed}, ${o.cases} file cases, ${o.plans} plan cases, ${o.api} API cases, ${o.workers} workers, timeout ${o.timeout} ms; ${os.cpus().length} CPUs, load ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}`);

const seeds = await prepareSeeds({ real: o.real as boolean });
log(`fuzz: ${seeds.length} seeds (${seeds.filter((s) => s.seed.real).length} derived from ../shared/data)`);
const pool = new CasePool({ workers: o.workers as number, timeoutMs: o.timeout as number });
const parts: [string, Tally][] = [];
let replay: Awaited<ReturnType<typeof replayFixtures>> = [];
const progress = (name: string, total: number) => (d: number) =>
  log(`  ${name} ${d}/${total} (${((performance.now() - t0) / 1000).toFixed(0)} s, RSS ${mib(process.memoryUsage.rss())})`);

try {
  if ((o.cases as number) > 0) parts.push(['files', await runFileCampaign(pool, seeds, { cases: o.cases as number, seed: o.seed as number, from: o.from as number, dump: o.dump as string, save: o.save as boolean, onProgress: progress('files', o.cases as number) })]);
  if ((o.plans as number) > 0) parts.push(['plans', await runPlanCampaign(pool, { cases: o.plans as number, seed: o.seed as number, save: o.save as boolean, onProgress: progress('plans', o.plans as number) })]);
  if ((o.api as number) > 0) parts.push(['api', await runApiCampaign({ cases: o.api as number, seed: o.seed as number, save: o.save as boolean, onProgress: progress('api', o.api as number) })]);
} finally {
  // Fixtures last, so that this run's new ones are replayed too.
  if (o.fixtures) replay = await replayFixtures(pool, listFixtures(), seeds);
  await pool.close();
}

const seconds = (performance.now() - t0) / 1000;
const rows: (string | number)[][] = [['part', 'cases', 'ok', 'error', 'crash', 'hang', 'slow', 'mean ms', 'p50 ms', 'p99 ms', 'max ms']];
for (const [name, t] of parts) {
  const mean = t.times.reduce((s, x) => s + x, 0) / Math.max(1, t.total);
  rows.push([name, t.total, t.counts.ok, t.counts.error, t.counts.crash, t.counts.hang, t.slow, mean.toFixed(1), t.quantile(0.5).toFixed(1), t.quantile(0.99).toFixed(1), t.quantile(1).toFixed(0)]);
}
const replayBad = replay.filter((r) => r.verdict.outcome === 'crash' || r.verdict.outcome === 'hang');
process.stdout.write(`${table(rows)}\n`);
process.stdout.write(`fixtures replayed: ${replay.length}, still failing: ${replayBad.length}\n`);
process.stdout.write(`peak RSS ${mib(pool.peakRss)} (campaign process with its ${o.workers} worker threads), peak worker heap+external ${mib(pool.peakWorkerMemory)}, worker restarts ${pool.restarts}; ${seconds.toFixed(0)} s\n`);
for (const [name, t] of parts) {
  for (const [sig, f] of t.failures) process.stdout.write(`FAIL ${name} ×${f.count}: ${f.verdict.outcome}: ${f.verdict.detail}\n    input: ${f.what}${f.fixture ? `\n    fixture: tests/fixtures/fuzz/${f.fixture}.json` : ''}\n    [${sig.slice(0, 80)}]\n`);
}
for (const [name, t] of parts) {
  for (const x of t.slowest) process.stdout.write(`slowest ${name}: ${x.ms.toFixed(0)} ms: ${x.what}\n`);
  for (const x of t.hungriest) process.stdout.write(`memory grew ${name}: ${mib(x.memory)} during: ${x.what}\n`);
}
for (const r of replayBad) process.stdout.write(`FAIL fixture ${r.fixture.name}: ${r.verdict.outcome}: ${r.verdict.detail}\n`);

if (o.json) {
  fs.mkdirSync(path.dirname(path.resolve(o.json as string)), { recursive: true });
  fs.writeFileSync(o.json as string, `${JSON.stringify({
    started, seconds, options: o, cpus: os.cpus().length, load: os.loadavg(), peakRss: pool.peakRss, peakWorkerMemory: pool.peakWorkerMemory,
    parts: Object.fromEntries(parts.map(([n, t]) => [n, { counts: t.counts, slow: t.slow, p50: t.quantile(0.5), p99: t.quantile(0.99), max: t.quantile(1), failures: [...t.failures.values()], slowest: t.slowest, hungriest: t.hungriest }])),
    fixtures: replay.map((r) => ({ name: r.fixture.name, verdict: r.verdict })),
  }, null, 2)}\n`);
}
const overMemory = pool.peakRss > (o['max-rss-mb'] as number) * 2 ** 20;
if (overMemory) process.stdout.write(`FAIL peak RSS ${mib(pool.peakRss)} is over --max-rss-mb ${o['max-rss-mb']}\n`);
process.exitCode = parts.some(([, t]) => t.failed > 0) || replayBad.length || overMemory ? 1 : 0;
