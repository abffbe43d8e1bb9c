/**
 * Export throughput and memory of GET /api/datasets/:id/export: a generated scene of BENCH_EXPORT_POINTS
 * (default 2.5M) points, built (or reused) under .tmp/bench-app, served by `vantage serve --workers 1` in a
 * child process, downloaded by curl to /dev/null. For each export: points/s, MB/s, and the server's resident
 * memory — before (after a warm-up export) and its peak during the export (VmHWM, reset through
 * /proc/<pid>/clear_refs before each run, so the peak is this export's).
 *
 *   node --import tsx tests/bench/app-export.ts        (part of npm run bench:app)
 */
import { execFileSync, spawn, type ChildProcess } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { REPO_ROOT } from '../data.ts';

export const BENCH_DIR = path.join(REPO_ROOT, '.tmp', 'bench-app');
export const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

export function vantage(args: string[]): any {
  const out = execFileSync(process.execPath, [cli, ...args, '--json'], { encoding: 'utf8', maxBuffer: 1 << 26, stdio: ['ignore', 'pipe', 'inherit'] });
  return out.trim() ? JSON.parse(out) : null;
}

/** A store holding the generated scene `export-<points>` (public), built once. */
export function ensureExportStore(points: string): { storeDir: string; dataset: string } {
  const storeDir = path.join(BENCH_DIR, 'export-store');
  const dataset = `export-${points.toLowerCase().replace(/[^a-z0-9]+/g, '-')}`;
  const marker = path.join(storeDir, `${dataset}.done`);
  if (!fs.existsSync(marker)) {
    fs.mkdirSync(BENCH_DIR, { recursive: true });
    const las = path.join(BENCH_DIR, `scene-${points}.las`);
    if (!fs.existsSync(las)) vantage(['generate', '--points', points, '--out', las]);
    vantage(['ingest', las, '--into', storeDir, '--dataset', dataset]);
    vantage(['access', dataset, '--store', storeDir, '--public']);
    fs.writeFileSync(marker, '');
  }
  return { storeDir, dataset };
}

export interface Served { url: string; pid: number; child: ChildProcess; stop(): Promise<void> }

/** `vantage serve --workers 1` on a free port; `pid` is the serving process (the launcher's child). */
export async function serve(storeDir: string, extra: string[] = []): Promise<Served> {
  const child = spawn(process.execPath, [cli, 'serve', '--store', storeDir, '--port', '0', '--host', '127.0.0.1', '--workers', '1', '--json', ...extra], {
    stdio: ['ignore', 'pipe', 'inherit'], detached: true,
  });
  const url = await new Promise<string>((resolve, reject) => {
    let out = '';
    child.stdout!.on('data', (c: Buffer) => {
      out += c;
      try { resolve(JSON.parse(out).url); } catch { /* incomplete */ }
    });
    child.once('exit', (code) => reject(new Error(`vantage serve exited with ${code}`)));
  });
  // bin/vantage.js re-executes node with allocator settings: the server is its child.
  const kids = execFileSync('pgrep', ['-P', String(child.pid)], { encoding: 'utf8' }).trim().split('\n').filter(Boolean).map(Number);
  const pid = kids[0] ?? child.pid!;
  return {
    url, pid, child,
    stop: () => new Promise<void>((resolve) => {
      if (child.exitCode !== null) return resolve();
      child.once('exit', () => resolve());
      process.kill(-child.pid!, 'SIGTERM');
    }),
  };
}

const kib = (pid: number, field: 'VmRSS' | 'VmHWM'): number => Number(new RegExp(`${field}:\\s+(\\d+)`).exec(fs.readFileSync(`/proc/${pid}/status`, 'utf8'))?.[1] ?? NaN);

/** curl's download of a URL to /dev/null: bytes and seconds, and the HTTP status. */
function curl(url: string): { status: number; bytes: number; seconds: number } {
  const out = execFileSync('curl', ['-s', '-o', '/dev/null', '-w', '%{http_code} %{size_download} %{time_total}', url], { encoding: 'utf8' });
  const [status, bytes, seconds] = out.trim().split(' ').map(Number);
  return { status: status!, bytes: bytes!, seconds: seconds! };
}

export interface ExportRow { what: string; points: number; mb: number; seconds: number; pointsPerS: number; mbPerS: number; rssBeforeMiB: number; peakMiB: number; growthMiB: number }

/** Exports of the dataset (whole LAS, whole LAZ, a quarter box LAZ), each measured as described above. */
export async function benchExport(points = process.env.BENCH_EXPORT_POINTS ?? '2.5M'): Promise<ExportRow[]> {
  const { storeDir, dataset } = ensureExportStore(points);
  const srv = await serve(storeDir);
  try {
    const meta = (await (await fetch(`${srv.url}/api/datasets/${dataset}`)).json()) as { min: number[]; max: number[]; points?: number; pointCount?: number };
    const [x0, y0] = meta.min as [number, number], [x1, y1] = meta.max as [number, number];
    const quarter = [x0, y0, -1e9, (x0 + x1) / 2, (y0 + y1) / 2, 1e9].join(',');
    const runs = [
      { what: 'whole, LAS', q: 'format=las' },
      { what: 'whole, LAZ', q: 'format=laz' },
      { what: 'quarter bbox, LAZ', q: `format=laz&bbox=${quarter}` },
    ];
    // Warm-up (code loaded and optimised, buffers allocated once), so "before" is the server as it runs.
    curl(`${srv.url}/api/datasets/${dataset}/export?format=laz&bbox=${x0},${y0},-1e9,${x0 + 10},${y0 + 10},1e9`);
    const rows: ExportRow[] = [];
    for (const r of runs) {
      const url = `${srv.url}/api/datasets/${dataset}/export?${r.q}`;
      const head = await fetch(url, { method: 'HEAD' });
      const n = Number(head.headers.get('x-vantage-points'));
      const before = kib(srv.pid, 'VmRSS');
      fs.writeFileSync(`/proc/${srv.pid}/clear_refs`, '5'); // resets VmHWM to the current RSS
      const d = curl(url);
      if (d.status !== 200) throw new Error(`${url}: HTTP ${d.status}`);
      const peak = kib(srv.pid, 'VmHWM');
      rows.push({
        what: r.what, points: n, mb: d.bytes / 1e6, seconds: d.seconds, pointsPerS: n / d.seconds, mbPerS: d.bytes / 1e6 / d.seconds,
        rssBeforeMiB: before / 1024, peakMiB: peak / 1024, growthMiB: (peak - before) / 1024,
      });
    }
    return rows;
  } finally {
    await srv.stop();
  }
}

export function exportTable(rows: ExportRow[]): string {
  const lines = ['| export | points | output MB | s | M points/s | MB/s | server RSS before (MiB) | peak during (MiB) | growth (MiB) |', '|---|---:|---:|---:|---:|---:|---:|---:|---:|'];
  for (const r of rows) {
    lines.push(`| ${r.what} | ${r.points.toLocaleString('en')} | ${r.mb.toFixed(1)} | ${r.seconds.toFixed(2)} | ${(r.pointsPerS / 1e6).toFixed(2)} | ${r.mbPerS.toFixed(1)} | ${r.rssBeforeMiB.toFixed(0)} | ${r.peakMiB.toFixed(0)} | ${r.growthMiB.toFixed(0)} |`);
  }
  return lines.join('\n');
}

if (import.meta.url === pathToFileURL(process.argv[1] ?? '').href) {
  const rows = await benchExport();
  console.log(exportTable(rows));
}
