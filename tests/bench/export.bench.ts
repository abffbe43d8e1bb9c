/**
 * npm run bench:export — 3D Tiles and COPC export speed and size, next to py3dtiles measured in the same run.
 *
 * Inputs (LAS, built once and reused): the issue's 6.28 M-point bench file (9 shifted copies of the largest
 * real sample, tests/bench/copies.ts, the file bench:ingest uses: LAS 1.4 PDRF 8, EPSG:2154) and the
 * generated demo scene (`vantage generate`, BENCH_EXPORT_SCENE points, default 6M; EPSG:32632). Each is
 * ingested fresh into .tmp/bench-export/store (not timed), then, one after the other:
 *  - `vantage export --format 3dtiles` and `--format copc` (the CLI, start-up included);
 *  - py3dtiles (PyPI, tests/bench/export-py3dtiles.ts) converting the same LAS to 3D Tiles 1.0 (.pnts) and
 *    1.1 (glTF), after a warm-up on a small real file (numba compiles py3dtiles' kernels once into its cache).
 * For each: wall and CPU seconds, points/s (input points / wall), bytes per point (every file of the output
 * / input points), tiles and the points they hold; gltf-validator on an evenly spread sample of each glTF
 * output's tiles (BENCH_VALIDATE tiles, default 40) and the tileset schema check on Vantage's.
 * Then the ratios of the same run, the figures of other tools the issue quotes (not measured here), and the
 * DTM/DSM/ortho build time per km² (export-rasters.ts).
 *
 * Options: BENCH_EXPORT_SCENE (default 6M), BENCH_ONLY=copies|scene, BENCH_VALIDATE (default 40), BENCH_REPEAT
 * (rounds of the tool runs per input, default 1).
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { openPointFile } from '@vantage/las';
import { bundleIsFresh } from '@vantage/workers/fresh';
import { REPO_ROOT, sharedData } from '../data.ts';
import { filesUnder, folderBytes, spread, tileAttributes, tilePoints, tilesetProblems, validateGlbs, type GlbCheck } from '../tiles3d-check.ts';
import { writeShiftedCopies } from './copies.ts';
import { PY3DTILES_VERSION, ensurePy3dtiles, py3dtiles } from './export-py3dtiles.ts';
import { rasterRow, rasterTable, type RasterRow } from './export-rasters.ts';
import { loadText, timed } from './export-timing.ts';

const DIR = path.join(REPO_ROOT, '.tmp', 'bench-export');
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const scenePoints = process.env.BENCH_EXPORT_SCENE ?? '6M';
const only = process.env.BENCH_ONLY;
const sample = Number(process.env.BENCH_VALIDATE ?? 40);
const repeat = Number(process.env.BENCH_REPEAT ?? 1);
fs.mkdirSync(DIR, { recursive: true });

const vantage = (args: string[]) => timed(process.execPath, [cli, ...args, '--json']);

interface Row { input: string; tool: string; points: number; tilePoints?: number; attributes?: string; wallS: number; cpuS: number; bytes: number; tiles?: number; check?: GlbCheck; schema?: string; load1: number }

function machine(): string {
  const mem = fs.readFileSync('/proc/meminfo', 'utf8');
  const kib = (k: string) => Number(new RegExp(`${k}:\\s+(\\d+)`).exec(mem)?.[1] ?? NaN);
  const git = (...a: string[]) => execFileSync('git', a, { cwd: REPO_ROOT, encoding: 'utf8' }).trim();
  const dirty = git('status', '--porcelain', '--untracked-files=no', '--', 'packages', 'apps').split('\n').filter(Boolean).length;
  return `nproc ${execFileSync('nproc', { encoding: 'utf8' }).trim()} (${os.cpus()[0]?.model ?? '?'}), load average ${loadText()} (1/5/15 min), ` +
    `memory available ${(kib('MemAvailable') / 2 ** 20).toFixed(1)} of ${(kib('MemTotal') / 2 ** 20).toFixed(1)} GiB, ` +
    `commit ${git('rev-parse', '--short', 'HEAD')} (${git('log', '-1', '--format=%cI')})${dirty ? `, ${dirty} tracked files under packages/ apps/ modified, not committed` : ''}, ` +
    `Node ${process.version}, py3dtiles ${PY3DTILES_VERSION}; ${bundles()}`;
}

/** Whether the CLI and the export's / ingest's workers run from their bundles (a stale one runs its sources through tsx: slower start-up). */
function bundles(): string {
  const stale = ['apps/cli/dist/main.mjs', 'packages/export/dist/laz-worker.mjs', 'packages/export/dist/tiles3d-worker.mjs', 'packages/lod/dist/worker.mjs'].filter((b) => !bundleIsFresh(path.join(REPO_ROOT, b)));
  return stale.length ? `stale bundles (their TypeScript sources ran through tsx): ${stale.join(', ')}` : 'CLI and workers from their fresh bundles';
}

async function pointCount(file: string): Promise<number> {
  const r = await openPointFile(file);
  const n = r.header.pointCount;
  await r.close();
  return n;
}

/** The gltf-validator result of an evenly spread sample of a folder's .glb tiles. */
const validateSample = (dir: string): Promise<GlbCheck> => validateGlbs(spread(filesUnder(dir, '.glb'), sample).map((f) => path.join(dir, f)));
const sumTilePoints = (dir: string, ext: string): number => filesUnder(dir, ext).reduce((s, f) => s + tilePoints(path.join(dir, f)), 0);
/** What the first tile (in name order) carries per point. */
const attributesOf = (dir: string, ext: string): string => tileAttributes(path.join(dir, filesUnder(dir, ext)[0]!)).join(', ');

const rasters: RasterRow[] = [];

async function benchInput(label: string, las: string): Promise<Row[]> {
  const points = await pointCount(las);
  const store = path.join(DIR, 'store');
  fs.rmSync(store, { recursive: true, force: true });
  console.error(`${label}: ingest (not timed) …`);
  vantage(['ingest', las, '--into', store, '--dataset', 'bench']);
  const rows: Row[] = [];

  // The tools one after the other, BENCH_REPEAT rounds: ratios are taken within a round.
  for (let k = 1; k <= repeat; k++) {
    const lab = repeat > 1 ? `${label}, round ${k}` : label;
    console.error(`${lab}: vantage export --format 3dtiles …`);
    const out3d = path.join(DIR, 'vantage-3dtiles');
    fs.rmSync(out3d, { recursive: true, force: true });
    const t3 = vantage(['export', 'bench', '--store', store, '--format', '3dtiles', '--out', out3d]);
    const rep3 = JSON.parse(t3.stdout) as { points: number; tiles: number };
    if (rep3.points !== points) throw new Error(`vantage 3dtiles wrote ${rep3.points} of ${points} points`);
    const schema = tilesetProblems(out3d).problems;
    rows.push({
      input: lab, tool: 'Vantage `--format 3dtiles` (glTF, 1.1)', points, tilePoints: sumTilePoints(out3d, '.glb'), attributes: attributesOf(out3d, '.glb'), wallS: t3.wallS, cpuS: t3.cpuS,
      bytes: folderBytes(out3d), tiles: rep3.tiles, check: await validateSample(out3d), schema: schema.length ? `${schema.length} problems: ${schema.slice(0, 3).join('; ')}` : 'clean', load1: t3.load1,
    });
    fs.rmSync(out3d, { recursive: true, force: true });

    // Its defaults (positions and RGB), then 1.1 with the two attributes every viewer styles by as well.
    const runs = [{ spec: '1.0', extra: [] }, { spec: '1.1', extra: [] }, { spec: '1.1', extra: ['intensity', 'classification'] }] as const;
    for (const { spec, extra } of runs) {
      console.error(`${lab}: py3dtiles convert --spec-version ${spec} ${extra.map((f) => `--extra-fields ${f}`).join(' ')} …`);
      const p = py3dtiles(las, path.join(DIR, `py3dtiles-${spec}`), spec, [...extra]);
      const what = `${spec === '1.0' ? '.pnts, 1.0' : 'glTF, 1.1'}, ${extra.length ? `RGB + ${extra.join(' + ')}` : 'RGB'}`;
      rows.push({
        input: lab, tool: `py3dtiles ${PY3DTILES_VERSION} (${what})`, points, tilePoints: sumTilePoints(p.out, spec === '1.0' ? '.pnts' : '.glb'), attributes: attributesOf(p.out, spec === '1.0' ? '.pnts' : '.glb'),
        wallS: p.wallS, cpuS: p.cpuS, bytes: p.bytes, tiles: p.tiles, check: spec === '1.1' ? await validateSample(p.out) : undefined, load1: p.load1,
      });
      fs.rmSync(p.out, { recursive: true, force: true });
    }

    console.error(`${lab}: vantage export --format copc …`);
    const copc = path.join(DIR, 'bench.copc.laz');
    const tc = vantage(['export', 'bench', '--store', store, '--format', 'copc', '--out', copc]);
    const repc = JSON.parse(tc.stdout) as { points: number; bytes: number };
    if (repc.points !== points) throw new Error(`vantage copc wrote ${repc.points} of ${points} points`);
    rows.push({ input: lab, tool: 'Vantage `--format copc`', points, wallS: tc.wallS, cpuS: tc.cpuS, bytes: repc.bytes, load1: tc.load1 });
    fs.rmSync(copc, { force: true });
  }

  console.error(`${label}: buildRasters (DTM, DSM, ortho) …`);
  rasters.push(await rasterRow(label, store, 'bench'));
  fs.rmSync(store, { recursive: true, force: true });
  return rows;
}

function validText(c: GlbCheck | undefined): string {
  if (!c) return 'n/a (.pnts)';
  const codes = Object.entries(c.codes).map(([k, n]) => `${k} ×${n}`).join(', ');
  return `${c.errors} errors in ${c.files} tiles${codes ? ` (${codes})` : ''}`;
}

function table(rows: Row[]): string {
  const out = [
    '| input | tool | points | points in tiles | s (wall) | CPU s | M points/s | MB | B/point | tiles | gltf-validator (sample) | tileset schema | load (1 min) |',
    '|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|---|---:|',
  ];
  for (const r of rows) {
    out.push(`| ${r.input} | ${r.tool} | ${r.points.toLocaleString('en')} | ${r.tilePoints?.toLocaleString('en') ?? ''} | ${r.wallS.toFixed(2)} | ${r.cpuS.toFixed(2)} | ` +
      `${(r.points / r.wallS / 1e6).toFixed(2)} | ${(r.bytes / 1e6).toFixed(1)} | ${(r.bytes / r.points).toFixed(2)} | ${r.tiles ?? ''} | ${r.tool.includes('copc') ? '' : validText(r.check)} | ${r.schema ?? ''} | ${r.load1.toFixed(2)} |`);
  }
  out.push('', 'Per point, in the first tile of each output:');
  for (const r of rows) if (r.attributes && !/, round (?!1$)\d+$/.test(r.input)) out.push(`- ${r.input.replace(/, round 1$/, '')}, ${r.tool}: ${r.attributes}`);
  return out.join('\n');
}

function ratios(rows: Row[]): string {
  const out: string[] = [];
  for (const input of [...new Set(rows.map((r) => r.input))]) {
    const v = rows.find((r) => r.input === input && r.tool.includes('3dtiles'))!;
    for (const p of rows.filter((r) => r.input === input && r.tool.startsWith('py3dtiles'))) {
      out.push(`- ${input}, Vantage 3D Tiles vs ${p.tool}: speed ${(p.wallS / v.wallS).toFixed(2)}× (wall), ${(p.cpuS / v.cpuS).toFixed(2)}× (CPU); ` +
        `bytes per point ${(v.bytes / v.points).toFixed(2)} vs ${(p.bytes / p.points).toFixed(2)} (${(v.bytes / p.bytes).toFixed(2)}×)`);
    }
  }
  return out.join('\n');
}

const inputs: [string, string][] = [];
if (only !== 'scene') {
  const copies = path.join(REPO_ROOT, '.tmp', 'bench', 'copies9.las');
  fs.mkdirSync(path.dirname(copies), { recursive: true });
  console.error('preparing 9 shifted copies of las_with_several_extra_byte_bloc.laz (reused when there) …');
  await writeShiftedCopies(sharedData('pdal/las_with_several_extra_byte_bloc.laz'), copies, 9);
  inputs.push(['real copies 6.28 M (LAS)', copies]);
}
if (only !== 'copies') {
  const scene = path.join(DIR, `scene-${scenePoints}.las`);
  if (!fs.existsSync(scene)) {
    console.error(`generating a ${scenePoints}-point scene …`);
    vantage(['generate', '--points', scenePoints, '--out', scene]);
  }
  inputs.push([`generated scene ${scenePoints} (LAS)`, scene]);
}

ensurePy3dtiles();
// Warm-up of both tools on a small real file: numba's compile cache for py3dtiles, the CLI bundle's first load.
const warm = sharedData('pdal/autzen_trim.las');
py3dtiles(warm, path.join(DIR, 'warm-py3dtiles'), '1.1');
fs.rmSync(path.join(DIR, 'warm-py3dtiles'), { recursive: true, force: true });
vantage(['info', warm, '--no-counts']);

const machineStart = machine();
const rows: Row[] = [];
for (const [label, file] of inputs) rows.push(...(await benchInput(label, file)));
const loadEnd = loadText();

console.log(`\nMachine at the start: ${machineStart}`);
console.log(`Load average at the end: ${loadEnd}\n`);
console.log(table(rows));
console.log(`\nSame-run ratios (py3dtiles time / Vantage time; Vantage size / py3dtiles size):\n${ratios(rows)}`);
console.log('\nQuoted from issue 15, not measured in this run (another machine or another day; PDAL, untwine and glTF-Transform are not installed here):' +
  '\n- PDAL writers.copc 0.59 M points/s, untwine 0.31 M points/s, COPC 4.75–5.7 bytes per point;' +
  '\n- py3dtiles 12.1 on the 6.28 M-point file: 0.42 M points/s (1.0), 0.30 M points/s (1.1 glTF), about 15 B/point, its glTF' +
  '\n  tiles failing the validator; re-encoded with glTF-Transform (16-bit quantization + meshopt): 6.9 B/point and valid;' +
  '\n- gotiler (Go) 3.3 M points/s published, on an 8-vCPU server.');
console.log(`\nDTM / DSM / orthophoto (@vantage/rasters buildRasters, default resolution and ground):\n${rasterTable(rasters)}`);
