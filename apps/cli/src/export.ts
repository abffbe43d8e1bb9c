/**
 * `vantage export <dataset> --store <dir> --format copc|laz|las [--bbox …] [--classes …] --out FILE`: a thin
 * command over @vantage/export's one-pass file writer. Everything that can be checked before the first
 * point is read (the format, the filter's text, the output folder) is checked first, so a typo costs no
 * minutes of export.
 */
import fs from 'node:fs';
import path from 'node:path';
import { DatasetExport, LazCompressPool, Tiles3dExport, parseBbox, parseClasses, type ExportFilter, type ExportFormat } from '@vantage/export';
import { Store } from '@vantage/store';
import { Progress } from './progress.ts';

const FORMATS: readonly ExportFormat[] = ['copc', 'laz', 'las'];

/** File name endings each format is expected under (a mismatch is written anyway, with a warning). */
const ENDINGS: Record<ExportFormat, RegExp> = { copc: /\.copc\.laz$/i, laz: /\.laz$/i, las: /\.las$/i };
const ENDING_TEXT: Record<ExportFormat, string> = { copc: '.copc.laz', laz: '.laz', las: '.las' };

export interface ExportCmdOptions { store: string; format: string; out: string; bbox?: string; classes?: string; workers?: number; json?: boolean }

/** --workers, checked: 1…64 threads, or undefined for each format's default. */
function workersOpt(o: ExportCmdOptions): number | undefined {
  if (o.workers !== undefined && (!Number.isInteger(o.workers) || o.workers < 1 || o.workers > 64)) throw new Error(`--workers must be 1…64, got ${o.workers}`);
  return o.workers;
}

/** The checked options, or an error naming the option and the problem. */
export function exportPlan(o: ExportCmdOptions): { format: ExportFormat; filter: ExportFilter; out: string; warnings: string[] } {
  const format = o.format.toLowerCase() as ExportFormat;
  if (!FORMATS.includes(format)) throw new Error(`--format: "${o.format}" is not one of ${FORMATS.join(', ')}, 3dtiles`);
  const filter: ExportFilter = {};
  if (o.bbox !== undefined) filter.bbox = parseBbox(o.bbox, '--bbox');
  if (o.classes !== undefined) filter.classes = parseClasses(o.classes, '--classes');
  const out = path.resolve(o.out);
  const dir = path.dirname(out);
  if (!fs.existsSync(dir)) throw new Error(`--out: cannot write ${o.out}: the folder ${dir} does not exist`);
  if (fs.existsSync(out) && fs.statSync(out).isDirectory()) throw new Error(`--out: ${o.out} is a folder, not a file`);
  try {
    fs.accessSync(dir, fs.constants.W_OK);
  } catch {
    throw new Error(`--out: cannot write ${o.out}: the folder ${dir} is not writable`);
  }
  const warnings: string[] = [];
  const ending = FORMATS.find((f) => ENDINGS[f].test(out));
  // .copc.laz also ends in .laz: a LAZ export there is mislabelled, a COPC one in plain .laz is still LAZ.
  const mismatch = format === 'laz' ? ending === 'copc' || !ENDINGS.laz.test(out) : !ENDINGS[format].test(out);
  if (mismatch) warnings.push(`--out ${path.basename(out)} does not end in ${ENDING_TEXT[format]}, the usual name ending of --format ${format}`);
  return { format, filter, out, warnings };
}

/**
 * --format 3dtiles: tileset.json and tiles/<key>.glb written into the folder --out (created; its parent must
 * exist). No --bbox / --classes: a tileset is the whole LOD tree. The tiles are made on --workers threads
 * (default: all cores; tiles3d/parallel.ts).
 */
async function export3dTiles(dataset: string, o: ExportCmdOptions): Promise<void> {
  if (o.bbox !== undefined || o.classes !== undefined) throw new Error('--format 3dtiles: --bbox and --classes are not supported (a tileset holds the whole dataset)');
  const out = path.resolve(o.out);
  if (!fs.existsSync(path.dirname(out))) throw new Error(`--out: cannot write ${o.out}: the folder ${path.dirname(out)} does not exist`);
  if (fs.existsSync(out) && !fs.statSync(out).isDirectory()) throw new Error(`--out: ${o.out} is a file; --format 3dtiles writes a folder`);
  const workers = workersOpt(o);
  const store = Store.open(o.store, { create: false });
  try {
    const t0 = performance.now();
    const ex = await Tiles3dExport.open(store, dataset);
    try {
      const bar = new Progress('exporting 3dtiles', ex.contentKeys().length, 'tiles', !o.json);
      const w = await ex.writeDir(out, (n) => bar.update(n), { workers });
      bar.stop();
      const seconds = (performance.now() - t0) / 1000;
      const r = {
        dataset, format: '3dtiles', out, frame: ex.frame.kind, tiles: w.tiles, points: w.points, bytes: w.bytes,
        bytesPerPoint: w.points ? w.bytes / w.points : 0, seconds, pointsPerSecond: w.points / Math.max(seconds, 1e-9),
        msPerTile: w.tiles ? w.tileMs.reduce((a, b) => a + b, 0) / w.tiles : 0,
      };
      if (ex.frame.note) process.stderr.write(`vantage: warning: ${ex.frame.note}\n`);
      process.stdout.write(o.json ? `${JSON.stringify(r, null, 2)}\n`
        : `${dataset} → ${out}: ${w.points.toLocaleString('en-US')} points in ${w.tiles} tiles, ${(w.bytes / 2 ** 20).toFixed(1)} MiB (${r.bytesPerPoint.toFixed(2)} B/pt) in ${seconds.toFixed(1)} s\n`);
    } finally {
      await ex.close();
    }
  } finally {
    store.close();
  }
}

export async function exportCmd(dataset: string, o: ExportCmdOptions): Promise<void> {
  if (o.format.toLowerCase() === '3dtiles') return export3dTiles(dataset, o);
  const plan = exportPlan(o);
  const workers = workersOpt(o);
  for (const w of plan.warnings) process.stderr.write(`vantage: warning: ${w}\n`);
  const store = Store.open(o.store, { create: false });
  const pool = plan.format === 'las' ? undefined : new LazCompressPool(workers);
  let bar: Progress | undefined;
  try {
    const t0 = performance.now();
    const ex = await DatasetExport.open(store, dataset, { format: plan.format, filter: plan.filter, lazPool: pool, onProgress: (n) => bar?.update(n) });
    try {
      bar = new Progress(`exporting ${plan.format}`, ex.pointsToRead, 'points', !o.json);
      const h = await ex.writeFile(plan.out);
      bar.update(ex.pointsToRead);
      bar.stop();
      const seconds = (performance.now() - t0) / 1000;
      const bytes = fs.statSync(plan.out).size;
      const r = {
        dataset, format: plan.format, out: plan.out, points: h.pointCount, bytes, bytesPerPoint: h.pointCount ? bytes / h.pointCount : 0,
        seconds, pointsPerSecond: h.pointCount / Math.max(seconds, 1e-9), pointFormat: h.pointFormat,
        ...(plan.filter.bbox ? { bbox: plan.filter.bbox } : {}), ...(plan.filter.classes ? { classes: plan.filter.classes } : {}),
        ...(plan.warnings.length ? { warnings: plan.warnings } : {}),
      };
      if (!h.pointCount) process.stderr.write(`vantage: warning: no point of ${dataset} matched the filter; ${plan.out} holds none\n`);
      const fmt = (n: number): string => Math.round(n).toLocaleString('en-US');
      process.stdout.write(o.json ? `${JSON.stringify(r, null, 2)}\n`
        : `${dataset} → ${plan.out}: ${fmt(r.points)} points as ${plan.format.toUpperCase()} (PDRF ${h.pointFormat}), ` +
          `${(bytes / 2 ** 20).toFixed(1)} MiB (${r.bytesPerPoint.toFixed(2)} B/pt) in ${seconds.toFixed(1)} s (${fmt(r.pointsPerSecond)} pts/s)\n`);
    } finally {
      bar?.stop();
      await ex.close();
    }
  } finally {
    await pool?.close();
    store.close();
  }
}
