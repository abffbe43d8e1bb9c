/**
 * npm run bench:ingest — LOD ingest throughput, memory and payload size.
 *
 * Inputs (built once under .tmp/bench, reused by later runs):
 *  - a generated 20 M-point scene (LAS 1.4 PDRF 7) and its LAZ;
 *  - 9 shifted copies of the largest real sample file (6.28 M points, PDRF 8 with extra bytes), LAS and LAZ.
 * Reference measured in the same run: a plain full read (decode) of each input, the floor any indexer pays.
 * External reference (not measurable here, from the issue, same kind of 2-core machine):
 * PotreeConverter 2.1 on a 6.28 M-point LAS 1.4 file: 6.1 s (LAS), 10.1 s (LAZ), 0.46 GiB peak RSS.
 *
 * Options: BENCH_POINTS (default 20M) for the generated scene, BENCH_ONLY=copies|scene.
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { openPointFile, createPointWriter } from '@vantage/las';
import { REPO_ROOT, sharedData } from '../data.ts';
import { writeShiftedCopies } from './copies.ts';

const dir = path.join(REPO_ROOT, '.tmp', 'bench');
fs.mkdirSync(dir, { recursive: true });
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const scenePoints = process.env.BENCH_POINTS ?? '20M';
const only = process.env.BENCH_ONLY;

function run(args: string[]): unknown {
  const out = execFileSync(process.execPath, [cli, ...args, '--json'], { encoding: 'utf8', maxBuffer: 1 << 26, stdio: ['ignore', 'pipe', 'inherit'] });
  return JSON.parse(out);
}

async function toLaz(src: string, dst: string): Promise<void> {
  if (fs.existsSync(dst)) return;
  const r = await openPointFile(src);
  const h = r.header;
  const w = await createPointWriter(dst, { pointFormat: h.pointFormat, version: '1.4', scale: h.scale, offset: h.offset, extraBytes: h.extraBytes, crs: h.crs, compress: true });
  for await (const b of r.records({ maxPoints: 1 << 18 })) await w.writeRecords(b.data.subarray(0, b.count * h.recordLength), b.count);
  await w.close();
  await r.close();
}

async function readSeconds(file: string): Promise<number> {
  const t0 = performance.now();
  const r = await openPointFile(file);
  let n = 0;
  for await (const b of r.records({ maxPoints: 1 << 18 })) n += b.count;
  await r.close();
  if (n !== r.header.pointCount) throw new Error(`${file}: read ${n} of ${r.header.pointCount} points`);
  return (performance.now() - t0) / 1000;
}

interface Row { input: string; points: number; readS: number; ingestS: number; commandS: number; ptsPerS: number; peakRssMiB: number; bytesPerPoint: number; nodes: number; depth: number }

async function bench(label: string, file: string): Promise<Row> {
  const readS = await readSeconds(file);
  const store = path.join(dir, `store-${label}`);
  fs.rmSync(store, { recursive: true, force: true });
  const t0 = performance.now();
  const res = run(['ingest', file, '--into', store]) as { datasets: { points: number; seconds: number; peakRss: number; bytesPerPoint: number; nodes: number; depth: number }[] };
  const commandS = (performance.now() - t0) / 1000; // the whole `vantage ingest` process, start-up included
  const d = res.datasets[0];
  fs.rmSync(store, { recursive: true, force: true });
  return { input: label, points: d.points, readS, ingestS: d.seconds, commandS, ptsPerS: d.points / d.seconds, peakRssMiB: d.peakRss / 2 ** 20, bytesPerPoint: d.bytesPerPoint, nodes: d.nodes, depth: d.depth };
}

const rows: Row[] = [];
if (only !== 'scene') {
  const copiesLas = path.join(dir, 'copies9.las');
  const copiesLaz = path.join(dir, 'copies9.laz');
  console.error('preparing 9 shifted copies of las_with_several_extra_byte_bloc.laz …');
  await writeShiftedCopies(sharedData('pdal/las_with_several_extra_byte_bloc.laz'), copiesLas, 9);
  await toLaz(copiesLas, copiesLaz);
  rows.push(await bench('real-copies-6.28M.las', copiesLas));
  rows.push(await bench('real-copies-6.28M.laz', copiesLaz));
}
if (only !== 'copies') {
  const sceneLas = path.join(dir, `scene-${scenePoints}.las`);
  const sceneLaz = path.join(dir, `scene-${scenePoints}.laz`);
  if (!fs.existsSync(sceneLas)) {
    console.error(`generating a ${scenePoints}-point scene …`);
    run(['generate', '--points', scenePoints, '--out', sceneLas]);
  }
  await toLaz(sceneLas, sceneLaz);
  rows.push(await bench(`scene-${scenePoints}.las`, sceneLas));
  rows.push(await bench(`scene-${scenePoints}.laz`, sceneLaz));
}

const cpu = os.cpus()[0]?.model ?? 'unknown CPU';
console.log(`\nmachine: ${os.cpus().length} × ${cpu}, ${(os.totalmem() / 2 ** 30).toFixed(0)} GiB RAM, Node ${process.version}; load average ${os.loadavg().map((l) => l.toFixed(2)).join(' ')}`);
console.log('input                       points      read s  ingest s  command s  ingest/read  M pts/s  peak RSS MiB  B/pt   nodes  depth');
for (const r of rows) {
  console.log(
    `${r.input.padEnd(26)} ${r.points.toLocaleString('en-US').padStart(11)} ${r.readS.toFixed(2).padStart(8)} ${r.ingestS.toFixed(2).padStart(9)} ${r.commandS.toFixed(2).padStart(10)} ` +
    `${(r.ingestS / r.readS).toFixed(2).padStart(12)} ${(r.ptsPerS / 1e6).toFixed(2).padStart(8)} ${r.peakRssMiB.toFixed(0).padStart(13)} ${r.bytesPerPoint.toFixed(2).padStart(5)} ${String(r.nodes).padStart(7)} ${String(r.depth).padStart(6)}`,
  );
}
console.log('\nreference (issue, PotreeConverter 2.1, 6.28 M points, same kind of machine): LAS 6.1 s (1.03 M pts/s), LAZ 10.1 s (0.62 M pts/s), 0.46 GiB peak RSS');
for (const r of rows.filter((x) => x.input.startsWith('real-copies'))) {
  const ref = r.input.endsWith('.laz') ? 10.1 : 6.1;
  console.log(`  ${r.input}: ${(ref / r.ingestS).toFixed(2)}× PotreeConverter's speed (whole command: ${(ref / r.commandS).toFixed(2)}×)`);
}
