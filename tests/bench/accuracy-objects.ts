/**
 * Building / vegetation accuracy (issue 13): filters.objects through the pipeline engine on generated scenes
 * (truth known) and on the labelled real tiles of shared/data, next to the oracle baseline the issue names:
 * one threshold on the scattering λ0/λ2 of the 20 nearest above-ground points, with HAG from the TRUE
 * ground and the threshold tuned on the tile itself (it knows the truth; Vantage does not).
 *
 * `objectsAccuracy()` prints the tables (npm run bench:accuracy calls it); the tests import the helpers.
 */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { openPointFile, type CrsInfo } from '@vantage/las';
import { generateScene, describeScene, sceneTruth } from '@vantage/scene';
import { loadKernel } from '@vantage/wasm-kernels';
import { Engine, builtinRegistry, defineNode, type PointPackage, type StreamInfo } from '@vantage/pipeline';
import { crsUnits } from '@vantage/store';
import { REPO_ROOT, sharedData } from '../data.ts';

/** A point cloud with its reference classes, in real coordinates. */
export interface LabelledCloud {
  name: string;
  n: number;
  xyz: Float64Array;
  truth: Uint8Array;
  returnNumber?: Uint8Array;
  numberOfReturns?: Uint8Array;
  crs: CrsInfo;
  scale: [number, number, number];
  offset: [number, number, number];
  /** The true height above ground where the source knows it exactly (generated scenes). */
  trueHag?: Float32Array;
}

/** A generated scene with its true classes (ground 2, road 11, vegetation 3/4/5, building 6, cars 1, noise, water). */
export function sceneCloud(points: number, seed = 1): LabelledCloud {
  const info = describeScene({ points, seed });
  const truth = sceneTruth({ points, seed });
  const xyz = new Float64Array(3 * points), cls = new Uint8Array(points), rn = new Uint8Array(points), nr = new Uint8Array(points);
  const hag = new Float32Array(points);
  const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
  let n = 0;
  for (const c of generateScene({ points, seed })) {
    const a = c.attributes;
    for (let i = 0; i < c.count; i++, n++) {
      const x = c.X[i] * sx + ox, y = c.Y[i] * sy + oy, zz = c.Z[i] * sz + oz;
      xyz[3 * n] = x; xyz[3 * n + 1] = y; xyz[3 * n + 2] = zz;
      cls[n] = (a.classification as Uint8Array)[i];
      rn[n] = (a.returnNumber as Uint8Array)[i]; nr[n] = (a.numberOfReturns as Uint8Array)[i];
      hag[n] = zz - truth.groundZ(x, y);
    }
  }
  return { name: `generated ${points / 1000}k seed ${seed}`, n, xyz, truth: cls, returnNumber: rn, numberOfReturns: nr, crs: info.crs as unknown as CrsInfo, scale: info.scale, offset: info.offset, trueHag: hag };
}

/** A labelled LAS/LAZ file of shared/data. */
export async function tileCloud(rel: string): Promise<LabelledCloud> {
  const f = await openPointFile(sharedData(rel));
  const h = f.header;
  const N = h.pointCount;
  const xyz = new Float64Array(3 * N), cls = new Uint8Array(N), rn = new Uint8Array(N), nr = new Uint8Array(N);
  let n = 0, returns = false;
  for await (const c of f.chunks()) {
    const a = c.attributes;
    const C = a.classification as Uint8Array, R = a.returnNumber as Uint8Array | undefined, NR = a.numberOfReturns as Uint8Array | undefined;
    if (R && NR) returns = true;
    for (let i = 0; i < c.count; i++, n++) {
      xyz[3 * n] = c.X[i] * h.scale[0] + h.offset[0]; xyz[3 * n + 1] = c.Y[i] * h.scale[1] + h.offset[1]; xyz[3 * n + 2] = c.Z[i] * h.scale[2] + h.offset[2];
      cls[n] = C[i];
      if (R && NR) { rn[n] = R[i]; nr[n] = NR[i]; }
    }
  }
  await f.close();
  return {
    name: rel, n, xyz: xyz.subarray(0, 3 * n), truth: cls.subarray(0, n), crs: h.crs ?? { source: 'none' },
    scale: [...h.scale] as [number, number, number], offset: [...h.offset] as [number, number, number],
    ...(returns ? { returnNumber: rn.subarray(0, n), numberOfReturns: nr.subarray(0, n) } : {}),
  };
}

/** Every `step`-th point of a cloud (a sparser survey of the same site). */
export function thinned(c: LabelledCloud, step: number): LabelledCloud {
  const keep: number[] = [];
  for (let i = 0; i < c.n; i += step) keep.push(i);
  const pick = (a?: Uint8Array) => a && Uint8Array.from(keep, (i) => a[i]);
  const xyz = new Float64Array(3 * keep.length);
  keep.forEach((i, j) => { xyz[3 * j] = c.xyz[3 * i]; xyz[3 * j + 1] = c.xyz[3 * i + 1]; xyz[3 * j + 2] = c.xyz[3 * i + 2]; });
  return {
    ...c, name: `${c.name} (1/${step})`, n: keep.length, xyz, truth: pick(c.truth)!, returnNumber: pick(c.returnNumber), numberOfReturns: pick(c.numberOfReturns),
    trueHag: c.trueHag && Float32Array.from(keep, (i) => c.trueHag![i]),
  };
}

/** What filters.ground should give when it knows the truth: 2 for bare earth (2, road 11), 7/9/18 kept, 1 else. */
export function trueGroundClasses(truth: Uint8Array): Uint8Array {
  return Uint8Array.from(truth, (c) => (c === 2 || c === 11 ? 2 : c === 7 || c === 9 || c === 18 ? c : 1));
}

/**
 * Height above the reference ground (class 2) of every point: mean ground height per 1 m cell, empty cells
 * filled from the nearest filled one (breadth-first), bilinear between cell centres. The baseline's "HAG
 * from the true ground", and the chain's HAG while filters.hag is not there.
 */
export function referenceHag(cloud: LabelledCloud): Float32Array {
  const cell = 1 / crsUnits(cloud.crs).horizontal.metres;
  const { n, xyz, truth } = cloud;
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (let i = 0; i < n; i++) { x0 = Math.min(x0, xyz[3 * i]); y0 = Math.min(y0, xyz[3 * i + 1]); x1 = Math.max(x1, xyz[3 * i]); y1 = Math.max(y1, xyz[3 * i + 1]); }
  const nx = Math.ceil((x1 - x0) / cell) + 2, ny = Math.ceil((y1 - y0) / cell) + 2;
  const sum = new Float64Array(nx * ny), cnt = new Uint32Array(nx * ny);
  for (let i = 0; i < n; i++) {
    if (truth[i] !== 2 && truth[i] !== 11) continue;
    const c = Math.floor((xyz[3 * i + 1] - y0) / cell) * nx + Math.floor((xyz[3 * i] - x0) / cell);
    sum[c] += xyz[3 * i + 2]; cnt[c]++;
  }
  const z = new Float64Array(nx * ny).fill(NaN), queue: number[] = [];
  for (let c = 0; c < nx * ny; c++) if (cnt[c]) { z[c] = sum[c] / cnt[c]; queue.push(c); }
  for (let h = 0; h < queue.length; h++) {
    const c = queue[h], cx = c % nx, cy = (c - cx) / nx;
    for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {
      const ax = cx + dx, ay = cy + dy;
      if (ax < 0 || ay < 0 || ax >= nx || ay >= ny || !Number.isNaN(z[ay * nx + ax])) continue;
      z[ay * nx + ax] = z[c]; queue.push(ay * nx + ax);
    }
  }
  const out = new Float32Array(n);
  for (let i = 0; i < n; i++) {
    const fx = (xyz[3 * i] - x0) / cell - 0.5, fy = (xyz[3 * i + 1] - y0) / cell - 0.5;
    const cx = Math.max(0, Math.min(nx - 2, Math.floor(fx))), cy = Math.max(0, Math.min(ny - 2, Math.floor(fy)));
    const u = Math.max(0, Math.min(1, fx - cx)), v = Math.max(0, Math.min(1, fy - cy));
    const a = z[cy * nx + cx], b = z[cy * nx + cx + 1], c = z[(cy + 1) * nx + cx], d = z[(cy + 1) * nx + cx + 1];
    out[i] = xyz[3 * i + 2] - ((a * (1 - u) + b * u) * (1 - v) + (c * (1 - u) + d * u) * v);
  }
  return out;
}

// ---------------------------------------------------------------------------------------------- the chain

const clouds = new Map<string, { cloud: LabelledCloud; classes: Uint8Array; hag?: Float32Array }>();
const results = new Map<string, { classes: Uint8Array; hag: Float32Array }>();
let nextKey = 0;

/** Emits a registered cloud as packages (classification as given, HeightAboveGround when given). */
const cloudSource = defineNode({
  type: 'bench.cloud', kind: 'reader', description: 'a labelled cloud held in memory', inputs: {}, outputs: { out: 'points' }, requires: [], produces: [],
  options: z.object({ key: z.string() }).strict(),
  create(o) {
    const entry = clouds.get(o.key)!;
    const { cloud, classes, hag } = entry;
    const info = (): StreamInfo => {
      const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
      for (let i = 0; i < cloud.n; i++) for (let a = 0; a < 3; a++) { const v = cloud.xyz[3 * i + a]; if (v < min[a]) min[a] = v; if (v > max[a]) max[a] = v; }
      const dims: StreamInfo['dimensions'] = [{ name: 'classification', type: 'u8' }];
      if (cloud.returnNumber) dims.push({ name: 'returnNumber', type: 'u8' }, { name: 'numberOfReturns', type: 'u8' });
      if (hag) dims.push({ name: 'HeightAboveGround', type: 'f32' });
      return {
        pointCount: cloud.n, scale: cloud.scale, offset: cloud.offset, min: min as never, max: max as never, dimensions: dims,
        pointFormat: 1, crs: cloud.crs, source: { kind: 'derived', from: 'bench.cloud' },
      };
    };
    return {
      open: () => ({ out: info() }),
      async run(io) {
        const [sx, sy, sz] = cloud.scale, [ox, oy, oz] = cloud.offset;
        let seq = 0;
        for (let s = 0; s < cloud.n; s += io.maxPackagePoints) {
          const c = Math.min(io.maxPackagePoints, cloud.n - s);
          const X = new Int32Array(c), Y = new Int32Array(c), Z = new Int32Array(c);
          for (let i = 0; i < c; i++) {
            X[i] = Math.round((cloud.xyz[3 * (s + i)] - ox) / sx); Y[i] = Math.round((cloud.xyz[3 * (s + i) + 1] - oy) / sy); Z[i] = Math.round((cloud.xyz[3 * (s + i) + 2] - oz) / sz);
          }
          const attributes: PointPackage['attributes'] = { classification: classes.slice(s, s + c) };
          if (cloud.returnNumber) { attributes.returnNumber = cloud.returnNumber.slice(s, s + c); attributes.numberOfReturns = cloud.numberOfReturns!.slice(s, s + c); }
          if (hag) attributes.HeightAboveGround = hag.slice(s, s + c);
          await io.emit({ seq: seq++, start: s, count: c, X, Y, Z, attributes });
        }
      },
    };
  },
});

/** Keeps the classes (and HAG) a run ends with. */
const collectSink = defineNode({
  type: 'bench.collect', kind: 'writer', description: 'collects classification and HeightAboveGround', inputs: { in: 'points' }, outputs: {}, requires: ['classification'], produces: [],
  options: z.object({ key: z.string() }).strict(),
  create(o) {
    let n = 0;
    return {
      open: (i) => { n = i.in.pointCount; return {}; },
      async run(io) {
        const classes = new Uint8Array(n), hag = new Float32Array(n).fill(NaN);
        for await (const p of io.input()) {
          classes.set(p.attributes.classification as Uint8Array, p.start);
          if (p.attributes.HeightAboveGround) hag.set(p.attributes.HeightAboveGround as Float32Array, p.start);
        }
        results.set(o.key, { classes, hag });
      },
    };
  },
});

export const benchRegistry = () => {
  const r = builtinRegistry();
  r.register(cloudSource as never);
  r.register(collectSink as never);
  return r;
};

export interface ChainOptions {
  /** 'truth': the reference ground as filters.ground's output; 'vantage': filters.ground on the file's classes. */
  ground: 'truth' | 'vantage';
  /** Feed this HAG instead of running filters.hag (e.g. the generated scene's exact one). */
  hag?: Float32Array;
  maxPackagePoints?: number;
  workers?: number;
  /** Run on this engine (its registry must be benchRegistry()'s) instead of a new one. */
  engine?: Engine;
  /** Neither filters.hag nor a given HAG (to see filters.objects refuse its input). */
  omitHag?: boolean;
  /** Start with pipelines/classify.json's outlier node (filters.outliers classifying isolated points 7). */
  outliers?: boolean;
}

/** A node of pipelines/classify.json, as shipped (one home for its options). */
function classifyPlanNode(id: string): { id: string; type: string; options?: Record<string, unknown> } {
  const plan = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'pipelines/classify.json'), 'utf8')) as { nodes: { id: string; type: string; options?: Record<string, unknown> }[] };
  return plan.nodes.find((nd) => nd.id === id)!;
}

/** Runs [outliers →] [ground →] [hag →] objects on a cloud through the engine; returns the final classes and HAG. */
export async function runObjects(cloud: LabelledCloud, o: ChainOptions): Promise<{ classes: Uint8Array; hag: Float32Array; seconds: number; summary: unknown }> {
  const registry = o.engine?.registry ?? benchRegistry();
  const key = `c${nextKey++}`;
  // 'vantage': the file's own classes go in, as in pipelines/classify.json (filters.ground keeps 7, 9, 18).
  const classes = o.ground === 'truth' ? trueGroundClasses(cloud.truth) : cloud.truth;
  clouds.set(key, { cloud, classes, hag: o.hag });
  const nodes: { id: string; type: string; options?: Record<string, unknown> }[] = [{ id: 'read', type: 'bench.cloud', options: { key } }];
  if (o.outliers) nodes.push(classifyPlanNode('outliers'));
  if (o.ground === 'vantage') nodes.push({ id: 'ground', type: 'filters.ground' });
  if (!o.hag && !o.omitHag) {
    if (!registry.get('filters.hag')) throw new Error('filters.hag is not registered yet: pass hag');
    nodes.push({ id: 'hag', type: 'filters.hag' });
  }
  nodes.push({ id: 'objects', type: 'filters.objects' }, { id: 'out', type: 'bench.collect', options: { key } });
  const plan = {
    settings: { ...(o.maxPackagePoints ? { maxPackagePoints: o.maxPackagePoints } : {}), ...(o.workers ? { workers: o.workers } : {}) },
    nodes, connections: nodes.slice(1).map((nd, i) => ({ from: nodes[i].id, to: nd.id })),
  };
  const engine = o.engine ?? new Engine({ registry, threads: o.workers ?? 2 });
  const t0 = performance.now();
  try {
    const summary = await engine.start(plan).done;
    const r = results.get(key)!;
    return { ...r, seconds: (performance.now() - t0) / 1000, summary };
  } finally {
    clouds.delete(key);
    results.delete(key);
    if (!o.engine) await engine.close();
  }
}

// ---------------------------------------------------------------------------------------------- metrics

/** Category of an ASPRS class for the tables: ground (2, 11), vegetation (3-5), building (6), other (1), or none. */
export type Category = 'ground' | 'vegetation' | 'building' | 'other';
export const CATEGORIES: readonly Category[] = ['ground', 'vegetation', 'building', 'other'];
export function categoryOf(c: number): Category | null {
  if (c === 2 || c === 11) return 'ground';
  if (c >= 3 && c <= 5) return 'vegetation';
  if (c === 6) return 'building';
  if (c === 1) return 'other';
  return null;
}

export interface Accuracy {
  /** Points with a reference category (noise, water, overlap, never-classified are not counted). */
  n: number;
  overall: number;
  kappa: number;
  f1: Record<Category, number>;
  /** Exact ASPRS class agreement (road counts as ground), over the same points. */
  exact: number;
  /** Building vs vegetation: points whose reference is building or vegetation, right when predicted so. */
  buildingVsVegetation: number;
  /** F1 of each exact ASPRS class 1-6 (road counts as ground 2). */
  classF1: Record<number, number>;
  /** Counts by "reference category→predicted category". */
  confusion: Record<string, number>;
}

export function accuracy(truth: Uint8Array, pred: Uint8Array): Accuracy {
  const K = CATEGORIES.length, W = K + 1; // column K: predicted something outside the categories (counted wrong)
  const m = new Float64Array(K * W);
  let exact = 0, bvOk = 0, bvN = 0;
  for (let i = 0; i < truth.length; i++) {
    const t = categoryOf(truth[i]);
    if (!t) continue;
    const p = categoryOf(pred[i]);
    const ti = CATEGORIES.indexOf(t), pi = p ? CATEGORIES.indexOf(p) : K;
    m[ti * W + pi]++;
    if ((truth[i] === 11 ? 2 : truth[i]) === pred[i]) exact++;
    if (t === 'building' || t === 'vegetation') { bvN++; if (p === t) bvOk++; }
  }
  let n = 0, diag = 0;
  for (let a = 0; a < K; a++) for (let b = 0; b < W; b++) { n += m[a * W + b]; if (a === b) diag += m[a * W + b]; }
  let pe = 0;
  for (let a = 0; a < K; a++) {
    let row = 0, col = 0;
    for (let b = 0; b < W; b++) row += m[a * W + b];
    for (let b = 0; b < K; b++) col += m[b * W + a];
    pe += (row * col) / (n * n || 1);
  }
  const po = diag / (n || 1);
  const f1 = {} as Record<Category, number>;
  const confusion: Record<string, number> = {};
  CATEGORIES.forEach((c, a) => {
    let row = 0, col = 0;
    for (let b = 0; b < W; b++) { row += m[a * W + b]; if (m[a * W + b]) confusion[`${c}→${CATEGORIES[b] ?? 'unknown'}`] = m[a * W + b]; }
    for (let b = 0; b < K; b++) col += m[b * W + a];
    f1[c] = row + col ? (2 * m[a * W + a]) / (row + col) : NaN;
  });
  const classF1: Record<number, number> = {};
  for (let c = 1; c <= 6; c++) {
    let tp = 0, fp = 0, fn = 0;
    for (let i = 0; i < truth.length; i++) {
      if (!categoryOf(truth[i])) continue;
      const t = truth[i] === 11 ? 2 : truth[i];
      if (t === c && pred[i] === c) tp++; else if (pred[i] === c) fp++; else if (t === c) fn++;
    }
    classF1[c] = tp + fp + fn ? (2 * tp) / (2 * tp + fp + fn) : NaN;
  }
  return { n, overall: po, kappa: (po - pe) / (1 - pe || 1), f1, exact: exact / (n || 1), buildingVsVegetation: bvN ? bvOk / bvN : NaN, classF1, confusion };
}

// ---------------------------------------------------------------------------------------------- baseline

/**
 * The oracle baseline: above-ground points (reference class not ground / noise / water, HAG ≥ 2 m
 * from the true ground) are building when the scattering λ0/λ2 of their 20 nearest above-ground points is
 * below a threshold, vegetation otherwise; the threshold is the one that maximises building-vs-vegetation
 * accuracy on this very tile (it knows the truth). Returns that accuracy and the threshold.
 */
export async function scatteringBaseline(cloud: LabelledCloud, hag: Float32Array): Promise<{ accuracy: number; threshold: number }> {
  const sel: number[] = [];
  for (let i = 0; i < cloud.n; i++) {
    const t = categoryOf(cloud.truth[i]);
    if (t && t !== 'ground' && hag[i] >= 2) sel.push(i);
  }
  const m = sel.length;
  if (m < 21) return { accuracy: NaN, threshold: NaN };
  const xyz = new Float32Array(3 * m);
  const [ox, oy, oz] = [cloud.xyz[3 * sel[0]], cloud.xyz[3 * sel[0] + 1], cloud.xyz[3 * sel[0] + 2]];
  sel.forEach((i, j) => { xyz[3 * j] = cloud.xyz[3 * i] - ox; xyz[3 * j + 1] = cloud.xyz[3 * i + 1] - oy; xyz[3 * j + 2] = cloud.xyz[3 * i + 2] - oz; });
  const knn = await loadKernel('knn');
  const ev = knn.normals(xyz, m, 20).eigenvalues;
  // Reference building or vegetation points, by scattering: sweep every threshold (sorted values).
  const items: { s: number; b: boolean }[] = [];
  let total = 0;
  sel.forEach((i, j) => {
    const t = categoryOf(cloud.truth[i]);
    if (t !== 'building' && t !== 'vegetation') return;
    const s = Math.max(0, ev[3 * j]) / Math.max(1e-30, ev[3 * j + 2]);
    items.push({ s: Number.isFinite(s) ? s : 1, b: t === 'building' });
    total++;
  });
  // Reference building/vegetation points below 2 m are never called building or vegetation by the rule.
  let bvAll = 0;
  for (let i = 0; i < cloud.n; i++) { const t = categoryOf(cloud.truth[i]); if (t === 'building' || t === 'vegetation') bvAll++; }
  items.sort((a, b) => a.s - b.s);
  let veg = items.filter((x) => !x.b).length, best = veg, bestT = 0, bAcc = 0;
  // threshold after item k: items[0..k] building
  for (let k = 0; k < items.length; k++) {
    if (items[k].b) bAcc++; else veg--;
    if (bAcc + veg > best && (k + 1 === items.length || items[k + 1].s > items[k].s)) { best = bAcc + veg; bestT = items[k].s; }
  }
  void total;
  return { accuracy: best / bvAll, threshold: bestT };
}

// ---------------------------------------------------------------------------------------------- tables

export const REAL_TILES = ['lastools/house.laz', 'lastools/fusa.laz', 'lastools/lake.laz', 'pdal/las_with_several_extra_byte_bloc.laz', 'pdal/mvk-thin.las'];

const pct = (v: number) => (Number.isFinite(v) ? (100 * v).toFixed(1) : '—');

/** Prints the building/vegetation tables: generated scenes and real tiles, baseline next to Vantage. */
export async function objectsAccuracy(opts: { scenePoints?: number; seeds?: number[]; tiles?: string[]; log?: (s: string) => void } = {}): Promise<void> {
  const log = opts.log ?? ((s: string) => console.log(s));
  const registry = benchRegistry();
  const haveChain = !!registry.get('filters.ground') && !!registry.get('filters.hag');
  const engine = new Engine({ registry, threads: 2 });
  try {
    log('\n## Building / vegetation (filters.objects)\n');
    log('Categories: ground (2, road 11), vegetation (3/4/5), building (6), other (1). OA and kappa over these four; B/V = building-vs-vegetation accuracy over reference building and vegetation points. Baseline: λ0/λ2 of 20 neighbours < t with HAG from the true ground, t tuned on each tile (an oracle).\n');
    log('| data | ground from | points | OA | kappa | F1 ground | F1 building | F1 vegetation | F1 other | exact classes | F1 class 5 | B/V Vantage | B/V baseline (oracle t) | s |');
    log('|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|');
    const row = (name: string, from: string, a: Accuracy, base: { accuracy: number; threshold: number }, s: number) =>
      log(`| ${name} | ${from} | ${a.n} | ${pct(a.overall)} | ${pct(a.kappa)} | ${pct(a.f1.ground)} | ${pct(a.f1.building)} | ${pct(a.f1.vegetation)} | ${pct(a.f1.other)} | ${pct(a.exact)} | ${pct(a.classF1[5])} | ${pct(a.buildingVsVegetation)} | ${pct(base.accuracy)} (${base.threshold.toFixed(3)}) | ${s.toFixed(1)} |`);
    for (const seed of opts.seeds ?? [1, 2]) {
      const cloud = sceneCloud(opts.scenePoints ?? 400_000, seed);
      const base = await scatteringBaseline(cloud, cloud.trueHag!);
      const t = await runObjects(cloud, { ground: 'truth', hag: cloud.trueHag, engine });
      row(cloud.name, 'truth, exact HAG', accuracy(cloud.truth, t.classes), base, t.seconds);
      if (haveChain) {
        const v = await runObjects(cloud, { ground: 'vantage', engine });
        row(cloud.name, 'filters.ground → filters.hag', accuracy(cloud.truth, v.classes), base, v.seconds);
      }
    }
    const tiles: (() => Promise<LabelledCloud>)[] = (opts.tiles ?? REAL_TILES).map((rel) => () => tileCloud(rel));
    // Sparser surveys of the urban tiles (every 4th point: ~1 point/m² for fusa): the same method must hold.
    for (const rel of ['lastools/fusa.laz', 'lastools/house.laz']) if (!opts.tiles || opts.tiles.includes(rel)) tiles.push(async () => thinned(await tileCloud(rel), 4));
    for (const load of tiles) {
      const cloud = await load();
      const rel = cloud.name;
      const ref = referenceHag(cloud);
      const base = await scatteringBaseline(cloud, ref);
      // The chain's own HAG (filters.hag on the reference ground) where it exists.
      const hasHag = !!registry.get('filters.hag');
      const t = await runObjects(cloud, { ground: 'truth', engine, ...(hasHag ? {} : { hag: ref }) });
      row(rel, hasHag ? 'reference → filters.hag' : 'reference, bench HAG', accuracy(cloud.truth, t.classes), base, t.seconds);
      if (haveChain) {
        const v = await runObjects(cloud, { ground: 'vantage', engine });
        row(rel, 'filters.ground → filters.hag', accuracy(cloud.truth, v.classes), base, v.seconds);
      }
    }
  } finally {
    await engine.close();
  }
}

/** filters.objects alone (exact HAG given) on a generated scene: points per second of the node's own work. */
export async function objectsSpeed(points = 1_000_000, log = (s: string) => console.log(s)): Promise<number> {
  const cloud = sceneCloud(points, 1);
  const r = await runObjects(cloud, { ground: 'truth', hag: cloud.trueHag, workers: 2 });
  const o = (r.summary as { results: Record<string, Record<string, number>> }).results.objects;
  const s = (o.featuresMs + o.classifyMs) / 1000;
  log(`filters.objects, ${points} generated points (${o.candidates} above ground), 2 workers: features ${(o.featuresMs / 1000).toFixed(2)} s, ` +
    `segmentation/classes ${(o.classifyMs / 1000).toFixed(2)} s; ${(points / s / 1e6).toFixed(2)} M points/s (${(points / s * 3600 / 1e9).toFixed(2)} B points/hour); whole plan with source and sink ${r.seconds.toFixed(2)} s`);
  return points / s;
}

if (import.meta.url === `file://${process.argv[1]}`) {
  await objectsAccuracy();
  await objectsSpeed();
}
