/**
 * The 20 M-point demo store of the panorama figures (npm run bench:panorama), at .vantage/bench/panorama/:
 * `vantage generate --points 20M` (one epoch: the scene the figures name) into demo-20M.laz, then
 * `vantage ingest` into store/. Idempotent: each step is skipped when its result exists (the LAZ file; a
 * dataset in the store), so the bench and anyone doing performance work share one build (it is the one heavy
 * step: minutes on 2 cores). Run directly (`node --import tsx tests/bench/panorama/store.ts`) to build it alone.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const REPO_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../..');
export const BENCH_DIR = path.join(REPO_ROOT, '.vantage/bench/panorama');
export const BENCH_POINTS = process.env.BENCH_PANORAMA_POINTS ?? '20M';
export const BENCH_LAZ = path.join(BENCH_DIR, `demo-${BENCH_POINTS}.laz`);
// The agreed path for the 20 M store (common16.md); another size (a quick try) gets its own.
export const BENCH_STORE = path.join(BENCH_DIR, BENCH_POINTS === '20M' ? 'store' : `store-${BENCH_POINTS}`);
const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

export interface BenchStore { store: string; laz: string; dataset: string; points: number; seconds: { generate: number | null; ingest: number | null } }

function vantage(args: string[], json: boolean): string {
  return execFileSync(process.execPath, [CLI, ...args, ...(json ? ['--json'] : [])], {
    cwd: REPO_ROOT, encoding: 'utf8', maxBuffer: 1 << 26, stdio: ['ignore', json ? 'pipe' : 'inherit', 'inherit'],
  });
}

function datasets(): { id: string; points: number }[] {
  if (!fs.existsSync(BENCH_STORE)) return [];
  return (JSON.parse(vantage(['datasets', BENCH_STORE], true)) as { datasets: { id: string; points: number }[] }).datasets;
}

export function ensureBenchStore(log: (s: string) => void = (s) => console.error(s)): BenchStore {
  fs.mkdirSync(BENCH_DIR, { recursive: true });
  const seconds: BenchStore['seconds'] = { generate: null, ingest: null };
  if (!fs.existsSync(BENCH_LAZ)) {
    log(`panorama bench: generating ${BENCH_POINTS} points -> ${path.relative(REPO_ROOT, BENCH_LAZ)}`);
    const t0 = performance.now();
    // Written beside under a temporary name first, so that an interrupted run is not taken as done.
    const tmp = BENCH_LAZ.replace(/\.laz$/, '.partial.laz');
    vantage(['generate', '--points', BENCH_POINTS, '--out', tmp], false);
    fs.renameSync(tmp, BENCH_LAZ);
    seconds.generate = (performance.now() - t0) / 1000;
  }
  let list = datasets();
  if (list.length === 0) {
    log(`panorama bench: ingesting into ${path.relative(REPO_ROOT, BENCH_STORE)}`);
    const t0 = performance.now();
    vantage(['ingest', BENCH_LAZ, '--into', BENCH_STORE, '--public'], false);
    seconds.ingest = (performance.now() - t0) / 1000;
    list = datasets();
  }
  if (list.length !== 1) throw new Error(`panorama bench: expected one dataset in ${BENCH_STORE}, found ${list.length}`);
  const d = list[0];
  const points = Number(d.points);
  return { store: BENCH_STORE, laz: BENCH_LAZ, dataset: String(d.id), points, seconds };
}

if (process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url)) {
  const r = ensureBenchStore();
  console.log(JSON.stringify(r, null, 2));
}
