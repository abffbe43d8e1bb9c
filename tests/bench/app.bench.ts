/**
 * npm run bench:app — the web app's server paths on loopback, one run, everything on this machine:
 *
 * 1. Upload throughput: the generated scene (BENCH_UPLOAD_POINTS, default 2.5M points, ~90 MB LAS) sent to
 *    /api/uploads of `vantage serve --workers 1` with tus-js-client in Node (Bearer token), chunked as the
 *    web app's upload dialog does (16 MiB) and as one PATCH; against `curl -T` (one PUT) of the same file to a
 *    tiny Node http sink that writes the body to a file on the same disk. MB/s of each and the ratios.
 * 2. Time from the end of the upload (tus onSuccess) to the dataset listed by GET /api/datasets, with when
 *    the upload's status API first showed each stage.
 * 3. Export throughput and the server's memory (tests/bench/app-export.ts): whole LAS, whole LAZ, a quarter
 *    box as LAZ, downloaded by curl.
 *
 * The store of the uploads is made fresh each run under .tmp/bench-app/upload-store (a small real file goes
 * through the whole path first, as a warm-up); the scene file and the export store are reused. Prints the machine state (cores, load average) with the tables.
 */
import { execFile, execFileSync } from 'node:child_process';
import { promisify } from 'node:util';
import fs from 'node:fs';
import http from 'node:http';
import type { AddressInfo } from 'node:net';
import os from 'node:os';
import path from 'node:path';
import * as tus from 'tus-js-client';
import { sharedData } from '../data.ts';
import { BENCH_DIR, benchExport, cli, exportTable, serve, vantage } from './app-export.ts';

const points = process.env.BENCH_UPLOAD_POINTS ?? '2.5M';
const WEB_CHUNK = 16 * 2 ** 20; // apps/web/src/app/uploader.ts
const load = () => os.loadavg().map((x) => x.toFixed(2)).join(' / ');

function sceneFile(): string {
  fs.mkdirSync(BENCH_DIR, { recursive: true });
  const las = path.join(BENCH_DIR, `scene-${points}.las`);
  if (!fs.existsSync(las)) vantage(['generate', '--points', points, '--out', las]);
  return las;
}

interface Timed { bytes: number; seconds: number; mbPerS: number }

/** tus-js-client upload of `file`; resolves at onSuccess with the upload URL and the time taken. */
function tusUpload(endpoint: string, file: string, token: string, chunkSize: number, name: string): Promise<Timed & { url: string }> {
  const size = fs.statSync(file).size;
  return new Promise((resolve, reject) => {
    const t0 = performance.now();
    const up = new tus.Upload(fs.createReadStream(file), {
      endpoint, chunkSize, retryDelays: [], uploadSize: size,
      metadata: { filename: path.basename(file), name },
      headers: { authorization: `Bearer ${token}` },
      onSuccess: () => {
        const seconds = (performance.now() - t0) / 1000;
        resolve({ url: up.url!, bytes: size, seconds, mbPerS: size / 1e6 / seconds });
      },
      onError: reject,
    });
    up.start();
  });
}

/** `curl -T` of `file` to a Node http sink that writes what it receives to a file. */
async function curlPut(file: string): Promise<Timed> {
  const target = path.join(BENCH_DIR, 'sink.bin');
  const sink = http.createServer((req, res) => {
    const out = fs.createWriteStream(target);
    req.pipe(out);
    out.on('finish', () => { res.statusCode = 201; res.end(); });
  });
  await new Promise<void>((r) => sink.listen(0, '127.0.0.1', r));
  try {
    const port = (sink.address() as AddressInfo).port;
    // Asynchronously: the sink runs on this process's event loop.
    const { stdout: out } = await promisify(execFile)('curl', ['-s', '-T', file, '-H', 'Expect:', '-o', '/dev/null', '-w', '%{http_code} %{size_upload} %{time_total}', `http://127.0.0.1:${port}/sink`], { encoding: 'utf8' });
    const [status, bytes, seconds] = out.trim().split(' ').map(Number);
    if (status !== 201 || fs.statSync(target).size !== fs.statSync(file).size) throw new Error(`curl -T: HTTP ${status}, sink holds ${fs.statSync(target).size} bytes`);
    return { bytes: bytes!, seconds: seconds!, mbPerS: bytes! / 1e6 / seconds! };
  } finally {
    await new Promise((r) => sink.close(r));
    fs.rmSync(target, { force: true });
  }
}

async function getJson(url: string, token: string): Promise<any> {
  const r = await fetch(url, { headers: { authorization: `Bearer ${token}` } });
  if (r.status !== 200) throw new Error(`${url}: HTTP ${r.status} ${await r.text()}`);
  return r.json();
}

/** From upload end: when each status first showed, and when GET /api/datasets listed the dataset. */
async function untilVisible(base: string, uploadId: string, token: string, timeoutS = 900): Promise<{ stages: Record<string, number>; visible: number; dataset: string; points: number }> {
  const t0 = performance.now();
  const stages: Record<string, number> = {};
  const before = new Set(((await getJson(`${base}/api/datasets`, token)).datasets as { id: string }[]).map((d) => d.id));
  for (;;) {
    const s = await getJson(`${base}/api/uploads/${uploadId}`, token);
    const at = (performance.now() - t0) / 1000;
    stages[s.status] ??= at;
    if (s.status === 'failed' || s.status === 'cancelled') throw new Error(`upload ${uploadId} ${s.status}: ${JSON.stringify(s.error)}`);
    const list = (await getJson(`${base}/api/datasets`, token)).datasets as { id: string; points?: number; pointCount?: number }[];
    const fresh = list.find((d) => !before.has(d.id));
    if (fresh) return { stages, visible: (performance.now() - t0) / 1000, dataset: fresh.id, points: fresh.points ?? fresh.pointCount ?? 0 };
    if (at > timeoutS) throw new Error(`dataset of upload ${uploadId} not visible after ${timeoutS} s (status ${s.status})`);
    await new Promise((r) => setTimeout(r, 100));
  }
}

const file = sceneFile();
const size = fs.statSync(file).size;
console.error(`bench:app on ${os.cpus().length} cores (nproc ${execFileSync('nproc', { encoding: 'utf8' }).trim()}), load average ${load()} (1/5/15 min)`);
const loadStart = load();

// ---- uploads
const storeDir = path.join(BENCH_DIR, 'upload-store');
fs.rmSync(storeDir, { recursive: true, force: true });
const password = 'bench password 42';
execFileSync(process.execPath, [cli, 'user', 'add', 'bench', '--store', storeDir, '--json'], { env: { ...process.env, VANTAGE_PASSWORD: password }, stdio: ['ignore', 'ignore', 'inherit'] });
const token = vantage(['token', 'create', 'bench', '--store', storeDir]).token as string;
const srv = await serve(storeDir);
let rows: string[] = [];
let visibleLine = '';
try {
  const endpoint = `${srv.url}/api/uploads`;
  // Warm-up: a small real file through the whole path (upload, verification, ingest, listing), so the
  // measured upload does not pay for loading the server's upload and ingest code.
  const warm = await tusUpload(endpoint, sharedData('pdal/mvk-thin.las'), token, WEB_CHUNK, 'warm-up');
  await untilVisible(srv.url, warm.url.split('/').pop()!, token);
  const curl1 = await curlPut(file);
  const chunked = await tusUpload(endpoint, file, token, WEB_CHUNK, 'bench chunked');
  const v = await untilVisible(srv.url, chunked.url.split('/').pop()!, token);
  // Once the first ingest is done (no CPU taken from the upload): one PATCH, then cancelled before its ingest.
  const single = await tusUpload(endpoint, file, token, Infinity, 'bench single');
  await fetch(single.url, { method: 'DELETE', headers: { authorization: `Bearer ${token}`, 'tus-resumable': '1.0.0' } });
  const curl2 = await curlPut(file);
  const curlBest = curl1.mbPerS >= curl2.mbPerS ? curl1 : curl2;
  const row = (what: string, t: Timed) => `| ${what} | ${(t.bytes / 1e6).toFixed(1)} | ${t.seconds.toFixed(2)} | ${t.mbPerS.toFixed(0)} | ${(t.mbPerS / curlBest.mbPerS).toFixed(2)} |`;
  rows = [
    '| upload | MB | s | MB/s | vs curl -T |', '|---|---:|---:|---:|---:|',
    row('tus-js-client → /api/uploads, 16 MiB chunks (the web app\'s)', chunked),
    row('tus-js-client → /api/uploads, one PATCH', single),
    row('curl -T → Node http sink (before the uploads)', curl1),
    row('curl -T → Node http sink (after)', curl2),
  ];
  const st = Object.entries(v.stages).map(([k, s]) => `${k} ${s.toFixed(1)} s`).join(', ');
  visibleLine = `upload end → dataset "${v.dataset}" (${v.points.toLocaleString('en')} points) listed by GET /api/datasets: **${v.visible.toFixed(1)} s** (status first seen: ${st})`;
} finally {
  await srv.stop();
}

// ---- exports
const exportRows = await benchExport();

console.log(`\nMachine: nproc ${execFileSync('nproc', { encoding: 'utf8' }).trim()}, load average ${loadStart} at the start, ${load()} at the end (1/5/15 min)`);
console.log(`Input: ${path.basename(file)} (${(size / 1e6).toFixed(1)} MB, generated scene of ${points} points)\n`);
console.log(rows.join('\n'));
console.log(`\n${visibleLine}\n`);
console.log(exportTable(exportRows));
