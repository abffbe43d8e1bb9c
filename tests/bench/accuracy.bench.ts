/**
 * npm run bench:accuracy — ground filter accuracy (ISPRS filter-test metrics, Sithole & Vosselman 2004) on
 * the ISPRS reference samples next to PDAL SMRF (defaults, and tuned per sample as published), on generated
 * scenes (truth known) and on the real tiles with (partial) ground labels; then ground-filter speed; then
 * the building / vegetation tables of accuracy-objects.ts where that module exists.
 * Options: --no-speed skips the speed runs, --points-10m=false skips the 10 M-point scene.
 */
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { filterMetrics } from '@vantage/change';
import { groundFilter } from '@vantage/classify';
import { crsUnits } from '@vantage/store';
import { GROUND_CLASSES } from '@vantage/scene';
import { sharedData } from '../data.ts';
import { readCloud } from '../ground-data.ts';
import { groundThroughput } from './ground-speed.ts';

const here = path.dirname(fileURLToPath(import.meta.url));
const args = process.argv.slice(2);

/** PDAL 2.8.4 filters.smrf with default options (MANIFEST.md): total error % / kappa %. */
const PDAL_DEFAULT: Record<string, [number, number]> = {
  samp11: [9.92, 79.65], samp12: [3.15, 93.69], samp21: [2.45, 92.65], samp31: [3.39, 93.15], samp41: [6.46, 87.09], samp51: [5.60, 82.07], samp61: [1.01, 84.62],
};
const KEPT = new Set([7, 9, 18]);
const pct = (v: number, d = 2) => (100 * v).toFixed(d);
const pad = (s: string | number, n: number) => String(s).padStart(n);

async function isprs(): Promise<void> {
  console.log('\nGround filter on the ISPRS reference samples (one automatic configuration; PDAL figures from MANIFEST.md)');
  console.log(`${'sample'.padEnd(8)}${pad('Type I %', 10)}${pad('Type II %', 11)}${pad('total %', 9)}${pad('kappa %', 9)}${pad('PDAL total', 12)}${pad('PDAL kappa', 12)}${pad('ms', 7)}`);
  let st = 0, sk = 0, pt = 0, pk = 0;
  const names = Object.keys(PDAL_DEFAULT);
  for (const s of names) {
    const c = await readCloud(sharedData(`isprs/${s}-utm.laz`));
    const t0 = performance.now();
    const r = groundFilter(c);
    const ms = performance.now() - t0;
    const m = filterMetrics(c.cls, r.ground.map((g) => (g ? 2 : 1)));
    const [p, k] = PDAL_DEFAULT[s];
    st += m.total; sk += m.kappa; pt += p; pk += k;
    console.log(`${s.padEnd(8)}${pad(pct(m.typeI), 10)}${pad(pct(m.typeII), 11)}${pad(pct(m.total), 9)}${pad(pct(m.kappa, 1), 9)}${pad(p.toFixed(2), 12)}${pad(k.toFixed(2), 12)}${pad(ms.toFixed(0), 7)}`);
  }
  const n = names.length;
  console.log(`${'mean'.padEnd(8)}${pad('', 10)}${pad('', 11)}${pad(pct(st / n), 9)}${pad(pct(sk / n, 1), 9)}${pad((pt / n).toFixed(2), 12)}${pad((pk / n).toFixed(2), 12)}`);
  console.log('PDAL SMRF over all 15 samples: defaults 5.14 % / kappa 83.3 %; tuned per sample (Pingel et al. 2013) 2.97 % / 90.0 %');
}

async function scenes(): Promise<void> {
  const { describeScene, generateScene } = await import('@vantage/scene');
  console.log('\nGround filter on generated scenes (truth: ground + road; noise and water kept out, as filters.ground does)');
  console.log(`${'scene'.padEnd(18)}${pad('points', 9)}${pad('F1', 8)}${pad('precision', 11)}${pad('recall', 8)}${pad('accuracy', 10)}`);
  for (const seed of [1, 2, 3]) {
    const points = 300_000;
    const info = describeScene({ points, seed });
    const x = new Int32Array(points), y = new Int32Array(points), z = new Int32Array(points), cls = new Uint8Array(points);
    let o = 0;
    for (const ch of generateScene({ points, seed })) { x.set(ch.X, o); y.set(ch.Y, o); z.set(ch.Z, o); cls.set(ch.attributes.classification as Uint8Array, o); o += ch.count; }
    const ex = cls.map((k) => (KEPT.has(k) ? 1 : 0));
    const r = groundFilter({ x, y, z, scale: info.scale, offset: info.offset }, { exclude: ex });
    let tp = 0, fp = 0, fn = 0, tn = 0;
    for (let i = 0; i < points; i++) {
      if (ex[i]) continue;
      const t = GROUND_CLASSES.includes(cls[i]), p = r.ground[i] === 1;
      if (t && p) tp++; else if (p) fp++; else if (t) fn++; else tn++;
    }
    const prec = tp / (tp + fp), rec = tp / (tp + fn);
    console.log(`${`seed ${seed}`.padEnd(18)}${pad(points, 9)}${pad((2 * prec * rec / (prec + rec)).toFixed(4), 8)}${pad(prec.toFixed(4), 11)}${pad(rec.toFixed(4), 8)}${pad(((tp + tn) / (tp + tn + fp + fn)).toFixed(4), 10)}`);
  }
}

/** Real tiles whose class 2 is a partial labelling (autzen, lidR) or another tool's output (LAStools). */
async function realFiles(): Promise<void> {
  console.log('\nGround filter on real tiles with ground labels (labels are partial or a tool\'s output: agreement, not truth)');
  console.log(`${'file'.padEnd(26)}${pad('points', 9)}${pad('m/unit', 8)}${pad('labelled 2', 12)}${pad('of them ground %', 18)}${pad('Vantage ground', 16)}${pad('agree %', 9)}${pad('kappa %', 9)}${pad('ms', 7)}`);
  for (const f of ['pdal/autzen_trim.las', 'lidr/Megaplot.laz', 'lidr/Topography.laz', 'lastools/lake.laz', 'lastools/house.laz', 'lastools/fusa.laz']) {
    const c = await readCloud(sharedData(f));
    const u = crsUnits(c.crs);
    const ex = c.cls.map((k) => (KEPT.has(k) ? 1 : 0));
    const t0 = performance.now();
    const r = groundFilter(c, { unitXY: u.horizontal.metres, unitZ: u.vertical.metres, exclude: ex });
    const ms = performance.now() - t0;
    let lab = 0, hit = 0, ours = 0;
    const ref: number[] = [], pred: number[] = [];
    for (let i = 0; i < c.cls.length; i++) {
      if (ex[i]) continue;
      if (c.cls[i] === 2) { lab++; if (r.ground[i]) hit++; }
      if (r.ground[i]) ours++;
      ref.push(c.cls[i]); pred.push(r.ground[i] ? 2 : 1);
    }
    const m = filterMetrics(Uint8Array.from(ref), Uint8Array.from(pred));
    console.log(`${f.padEnd(26)}${pad(c.cls.length, 9)}${pad(u.horizontal.metres.toFixed(4), 8)}${pad(lab, 12)}${pad(pct(hit / lab), 18)}${pad(ours, 16)}${pad(pct(1 - m.total), 9)}${pad(pct(m.kappa, 1), 9)}${pad(ms.toFixed(0), 7)}`);
  }
}

async function speed(): Promise<void> {
  console.log('\nGround filter speed (groundFilter on one thread, generated scene ~9 pts/m², 1 m cells; PDAL filters.smrf: 0.87 M points/s on a 1.1 km² metric tile)');
  const sizes = [1_000_000, ...(args.includes('--points-10m=false') ? [] : [10_000_000])];
  for (const n of sizes) {
    const t = await groundThroughput(n);
    console.log(`${pad(n.toLocaleString('en-US'), 12)} points  ${pad(t.cells.toLocaleString('en-US'), 11)} cells  ${pad((t.ms / 1000).toFixed(2), 7)} s  ${pad((t.pointsPerSecond / 1e6).toFixed(2), 6)} M points/s`);
  }
}

await isprs();
await scenes();
await realFiles();
if (!args.includes('--no-speed')) await speed();
// Building / vegetation tables (H2): accuracy-objects.ts exports objectsAccuracy().
const objects = path.join(here, 'accuracy-objects.ts');
if (fs.existsSync(objects)) {
  const m = (await import(objects)) as { objectsAccuracy?: () => Promise<void> };
  await m.objectsAccuracy?.();
}
