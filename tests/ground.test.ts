/**
 * Ground filter and height above ground (@vantage/classify, filters.ground, filters.hag): accuracy on the
 * ISPRS reference samples against PDAL SMRF's default figures, the generated scene against its truth,
 * units, and identical output whatever the package size, worker count or memory budget.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { z } from 'zod';
import { createPointWriter, openPointFile } from '@vantage/las';
import { filterMetrics } from '@vantage/change';
import { GroundRaster, groundFilter, heightAboveGround } from '@vantage/classify';
import { GROUND_CLASSES, describeScene, generateScene, sceneTruth } from '@vantage/scene';
import { Engine, builtinRegistry, defineNode, type PointPackage, type StreamInfo } from '@vantage/pipeline';
import { sharedData } from './data.ts';
import { corridor, readCloud } from './ground-data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-ground-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

/** PDAL 2.8.4 filters.smrf with default options, total error per sample (MANIFEST.md). */
const PDAL_SMRF_DEFAULT: Record<string, number> = { samp11: 9.92, samp12: 3.15, samp21: 2.45, samp31: 3.39, samp41: 6.46, samp51: 5.60, samp61: 1.01 };
const US_FOOT = 1200 / 3937;

const asClasses = (ground: Uint8Array) => ground.map((g) => (g ? 2 : 1));

describe('ground filter on the ISPRS reference samples (one configuration)', () => {
  for (const [sample, pdal] of Object.entries(PDAL_SMRF_DEFAULT)) {
    it(`${sample}: total error below PDAL SMRF defaults (${pdal} %)`, async () => {
      const c = await readCloud(sharedData(`isprs/${sample}-utm.laz`));
      const r = groundFilter(c);
      const m = filterMetrics(c.cls, asClasses(r.ground));
      // The ISPRS densities (1.4–3 m spacing) keep 1 m cells, one piece and every cell of the box: the plain
      // global computation, whatever the sparse-data paths do.
      expect([r.stats.cell, r.stats.pieces, r.stats.cells]).toEqual([1, 1, r.grid.nx * r.grid.ny]);
      expect(m.n).toBe(c.x.length);
      expect(100 * m.total).toBeLessThan(pdal);
      expect(m.kappa).toBeGreaterThan(0.75);
    }, 30_000);
  }
});

describe('ground under cover and points below solid ground', () => {
  it('finds the ground of a forest plot seen through canopy gaps (lidR Megaplot: ≥ 97 % of its labelled ground)', async () => {
    // Each ground hit is a pit more than 5 m below the canopy cells around it: SMRF's low-noise step alone
    // dropped them as outliers (73.7 % found), and the canopy became the surface.
    const c = await readCloud(sharedData('lidr/Megaplot.laz'));
    const r = groundFilter(c);
    let lab = 0, hit = 0;
    for (let i = 0; i < c.cls.length; i++) if (c.cls[i] === 2) { lab++; hit += r.ground[i]; }
    expect(hit / lab).toBeGreaterThan(0.97);
    expect(r.stats.coveredCells).toBeGreaterThan(0);
  }, 30_000);

  it('still drops a scattered cluster of points far below solid ground (multipath), which cannot vouch for each other', () => {
    const side = 60, xs: number[] = [], ys: number[] = [], zs: number[] = [];
    for (let j = 0; j < side; j++) for (let i = 0; i < side; i++) { xs.push(i + 0.5); ys.push(j + 0.5); zs.push(0.02 * i); }
    const deep: number[] = [];
    for (let t = 0; t < 12; t++) { deep.push(xs.length); xs.push(25.3 + ((t * 7) % 9)); ys.push(27.7 + ((t * 5) % 8)); zs.push(-25 + 0.3 * (t % 4)); }
    const r = groundFilter({ x: Float64Array.from(xs), y: Float64Array.from(ys), z: Float64Array.from(zs) });
    for (const i of deep) expect(r.ground[i]).toBe(0);
    expect(r.stats.ground).toBe(side * side);
  });
});

/** A generated scene as typed arrays, its truth classes and the noise / water points the node keeps out. */
function scene(points: number, seed: number) {
  const info = describeScene({ points, seed });
  const x = new Int32Array(points), y = new Int32Array(points), zz = new Int32Array(points), cls = new Uint8Array(points);
  let o = 0;
  for (const ch of generateScene({ points, seed })) {
    x.set(ch.X, o); y.set(ch.Y, o); zz.set(ch.Z, o); cls.set(ch.attributes.classification as Uint8Array, o);
    o += ch.count;
  }
  const exclude = cls.map((k) => (k === 7 || k === 9 || k === 18 ? 1 : 0));
  return { coords: { x, y, z: zz, scale: info.scale, offset: info.offset }, cls, exclude, info };
}

describe('ground filter and HAG on the generated scene', () => {
  const s = scene(150_000, 3);
  const r = groundFilter(s.coords, { exclude: s.exclude });

  it('finds the ground (ground + road) with F1 ≥ 0.995 and accuracy ≥ 0.99', () => {
    let tp = 0, fp = 0, fn = 0, tn = 0;
    for (let i = 0; i < s.cls.length; i++) {
      if (s.exclude[i]) { expect(r.ground[i]).toBe(0); continue; }
      const t = GROUND_CLASSES.includes(s.cls[i]), p = r.ground[i] === 1;
      if (t && p) tp++; else if (p) fp++; else if (t) fn++; else tn++;
    }
    const f1 = (2 * tp) / (2 * tp + fp + fn);
    expect(f1).toBeGreaterThan(0.995);
    expect((tp + tn) / (tp + tn + fp + fn)).toBeGreaterThan(0.99);
  });

  it('heights above the found ground match the true terrain (median error < 2 cm, 95 % < 15 cm)', () => {
    const { hag } = heightAboveGround(s.coords, r.ground);
    const truth = sceneTruth({ points: 150_000, seed: 3 });
    const [sx, sy, sz] = s.info.scale, [ox, oy, oz] = s.info.offset;
    const err: number[] = [];
    let roofs = 0;
    for (let i = 0; i < s.cls.length; i++) {
      if (s.exclude[i]) continue;
      const x = s.coords.x[i] * sx + ox, y = s.coords.y[i] * sy + oy, zr = s.coords.z[i] * sz + oz;
      err.push(Math.abs(hag[i] - (zr - truth.groundZ(x, y))));
      if (s.cls[i] === 6 && hag[i] > 2.5) roofs++;
    }
    err.sort((a, b) => a - b);
    expect(err[err.length >> 1]).toBeLessThan(0.02);
    expect(err[Math.floor(0.95 * err.length)]).toBeLessThan(0.15);
    expect(roofs).toBeGreaterThan(0.8 * s.cls.filter((k) => k === 6).length);
  });

  it('does not depend on the order of the points', () => {
    const n = s.cls.length;
    const perm = new Uint32Array(n);
    for (let i = 0; i < n; i++) perm[i] = (i * 7919 + 13) % n; // 7919 is prime and does not divide n
    const pick = (a: Int32Array) => { const b = new Int32Array(n); for (let i = 0; i < n; i++) b[i] = a[perm[i]]; return b; };
    const ex = new Uint8Array(n);
    for (let i = 0; i < n; i++) ex[i] = s.exclude[perm[i]];
    const q = groundFilter({ ...s.coords, x: pick(s.coords.x), y: pick(s.coords.y), z: pick(s.coords.z) }, { exclude: ex });
    for (let i = 0; i < n; i++) if (q.ground[i] !== r.ground[perm[i]]) expect.fail(`point ${perm[i]} differs`);
  });
});

async function runPlan(nodes: unknown[], opts: { threads?: number; memoryBudget?: number; maxPackagePoints?: number; registry?: ReturnType<typeof builtinRegistry> } = {}) {
  const ids = (nodes as { id: string }[]).map((n) => n.id);
  const plan = { nodes, connections: ids.slice(1).map((id, i) => ({ from: ids[i], to: id })), settings: { maxPackagePoints: opts.maxPackagePoints ?? 65_536 } };
  const engine = new Engine({ registry: opts.registry ?? builtinRegistry(), threads: opts.threads ?? 2, memoryBudget: opts.memoryBudget });
  try {
    return await engine.start(plan).done;
  } finally {
    await engine.close();
  }
}

const groundPlan = (input: string, output: string) => [
  { id: 'read', type: 'readers.las', options: { path: input } },
  { id: 'ground', type: 'filters.ground' },
  { id: 'hag', type: 'filters.hag' },
  { id: 'write', type: 'writers.las', options: { path: output } },
];

async function readColumns(file: string) {
  const r = await openPointFile(file);
  const cls: number[] = [], orig: number[] = [], hag: number[] = [];
  const parts: Buffer[] = [];
  for await (const b of r.records()) parts.push(Buffer.from(b.data));
  for await (const c of r.chunks()) {
    cls.push(...(c.attributes.classification as Uint8Array));
    if (c.attributes.originalClassification) orig.push(...(c.attributes.originalClassification as Uint8Array));
    if (c.attributes.HeightAboveGround) hag.push(...(c.attributes.HeightAboveGround as Float32Array));
  }
  await r.close();
  return { cls: Uint8Array.from(cls), orig: Uint8Array.from(orig), hag: Float32Array.from(hag), records: Buffer.concat(parts) };
}

describe('filters.ground and filters.hag in a pipeline', () => {
  it('a tile in US survey feet with a feet CRS gets the same classes as the tile in metres', async () => {
    const c = await readCloud(sharedData('isprs/samp11-utm.laz'));
    // The same integer grid, with scale and offset expressed in feet: the same points, another unit.
    const feet = path.join(tmp, 'samp11-ft.las');
    const wkt = 'PROJCS["test / US survey feet",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],' +
      'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],PARAMETER["central_meridian",9],' +
      'PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],UNIT["US survey foot",0.3048006096012192]]';
    const w = await createPointWriter(feet, {
      pointFormat: 0, version: '1.2', crs: { source: 'wkt', wkt },
      scale: c.scale.map((v) => v / US_FOOT) as [number, number, number], offset: c.offset.map((v) => v / US_FOOT) as [number, number, number],
    });
    await w.writeChunk({ count: c.x.length, X: c.x, Y: c.y, Z: c.z, attributes: { classification: c.cls } });
    await w.close();
    const outM = path.join(tmp, 'm.las'), outF = path.join(tmp, 'ft.las');
    const sm = await runPlan(groundPlan(sharedData('isprs/samp11-utm.laz'), outM));
    const sf = await runPlan(groundPlan(feet, outF));
    expect(sf.results.ground.metresPerUnit).toBeCloseTo(US_FOOT, 12);
    expect(sm.results.ground.metresPerUnit).toBe(1);
    const a = await readColumns(outM), b = await readColumns(outF);
    expect(b.cls).toEqual(a.cls);
    expect(100 * filterMetrics(c.cls, a.cls).total).toBeLessThan(PDAL_SMRF_DEFAULT.samp11);
    // The original classes are kept; heights come out in the file's own unit.
    expect(a.orig).toEqual(c.cls);
    for (let i = 0; i < a.hag.length; i += 97) expect(b.hag[i] * US_FOOT).toBeCloseTo(a.hag[i], 2);
  }, 60_000);

  it('gives byte-identical files for any package size, worker count and memory budget', async () => {
    const file = sharedData('lidr/Topography.laz'); // has water (9): it must keep its class
    const cases = [
      { maxPackagePoints: 65_536, threads: 2 },
      { maxPackagePoints: 3_000, threads: 1 },
      { maxPackagePoints: 20_000, threads: 3, memoryBudget: 4 << 20 }, // small budget: the spools go to disk
    ];
    const outs: Buffer[] = [];
    let first: Awaited<ReturnType<typeof readColumns>> | undefined;
    for (const [i, c] of cases.entries()) {
      const out = path.join(tmp, `det-${i}.las`);
      const s = await runPlan(groundPlan(file, out), c);
      if (c.memoryBudget) expect(s.results.ground.spilledBytes as number).toBeGreaterThan(0);
      const cols = await readColumns(out);
      first ??= cols;
      outs.push(cols.records);
    }
    expect(outs[1].equals(outs[0])).toBe(true);
    expect(outs[2].equals(outs[0])).toBe(true);
    const { cls, orig } = first!;
    let water = 0;
    for (let i = 0; i < cls.length; i++) {
      if (orig[i] === 9) { water++; expect(cls[i]).toBe(9); } else expect([1, 2]).toContain(cls[i]);
    }
    expect(water).toBe(3_897);
  }, 120_000);

  it('filters.hag names the node and the field when the input has no ground points', async () => {
    const file = path.join(tmp, 'noground.las');
    const w = await createPointWriter(file, { pointFormat: 0, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
    const n = 400, X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n), cls = new Uint8Array(n).fill(1);
    for (let i = 0; i < n; i++) { X[i] = (i % 20) * 100; Y[i] = Math.floor(i / 20) * 100; }
    await w.writeChunk({ count: n, X, Y, Z, attributes: { classification: cls } });
    await w.close();
    const nodes = [{ id: 'read', type: 'readers.las', options: { path: file } }, { id: 'hag', type: 'filters.hag' }, { id: 'write', type: 'writers.las', options: { path: path.join(tmp, 'x.las') } }];
    await expect(runPlan(nodes)).rejects.toThrow(/node hag \(filters\.hag\).*classification.*no ground points \(class 2\)/);
  });

  it('filters.hag names the node and the field when the input has no classification', async () => {
    const registry = builtinRegistry();
    registry.register(defineNode({
      type: 'test.xyz', kind: 'reader', description: 'points without attributes', inputs: {}, outputs: { out: 'points' }, requires: [], produces: [],
      options: z.object({}).strict(),
      create: () => ({
        open: () => ({ out: { pointCount: 10, scale: [1, 1, 1], offset: [0, 0, 0], min: [0, 0, 0], max: [9, 0, 0], dimensions: [], pointFormat: 0, crs: { source: 'none' }, source: { kind: 'derived', from: 'test' } } }),
        async run(io) {
          const pkg: PointPackage = { seq: 0, start: 0, count: 10, X: Int32Array.from({ length: 10 }, (_, i) => i), Y: new Int32Array(10), Z: new Int32Array(10), attributes: {} };
          await io.emit(pkg);
        },
      }),
    }) as never);
    const nodes = [{ id: 'src', type: 'test.xyz' }, { id: 'hag', type: 'filters.hag' }, { id: 'write', type: 'writers.las', options: { path: path.join(tmp, 'y.las') } }];
    await expect(runPlan(nodes, { registry })).rejects.toThrow(/hag \(filters\.hag\).*classification/);
  });

  it('says that it assumed metres when the input has no CRS', async () => {
    const file = path.join(tmp, 'nocrs.las');
    const w = await createPointWriter(file, { pointFormat: 0, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
    const n = 900, X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
    for (let i = 0; i < n; i++) { X[i] = (i % 30) * 100; Y[i] = Math.floor(i / 30) * 100; Z[i] = i === 465 ? 500 : 0; }
    await w.writeChunk({ count: n, X, Y, Z, attributes: { classification: new Uint8Array(n) } });
    await w.close();
    const out = path.join(tmp, 'nocrs-out.las');
    const s = await runPlan(groundPlan(file, out));
    expect(s.results.ground.warnings).toEqual([expect.stringMatching(/no CRS.*metres/)]);
    const { cls } = await readColumns(out);
    expect(cls[465]).toBe(1); // 5 m above a flat square: an object
    expect(cls.filter((k) => k === 2).length).toBe(n - 1);
  });
});

describe('streaming (raster while collecting, classes on replay)', () => {
  const s = scene(60_000, 5);
  const n = s.cls.length;

  it('GroundRaster gives the same surface and classes for any batches and batch order', () => {
    const whole = groundFilter(s.coords, { exclude: s.exclude });
    const r = new GroundRaster();
    const cuts = [0, 7, 4_000, 4_001, 31_000, n];
    const batch = (b: number) => {
      const [a, e] = [cuts[b], cuts[b + 1]];
      return { c: { ...s.coords, x: s.coords.x.subarray(a, e), y: s.coords.y.subarray(a, e), z: s.coords.z.subarray(a, e) }, ex: s.exclude.subarray(a, e), a };
    };
    for (const b of [3, 0, 4, 2, 1]) { const { c, ex } = batch(b); r.add(c, ex); }
    const surf = r.surface();
    expect(surf.dem).toEqual(whole.surface);
    for (let b = 0; b < cuts.length - 1; b++) {
      const { c, ex, a } = batch(b);
      expect(surf.classify(c, ex)).toEqual(whole.ground.subarray(a, a + c.x.length));
    }
    expect(surf.stats).toEqual(whole.stats);
  });

  it('the nodes equal groundFilter and heightAboveGround on the arrays, though the stream understates its bounds and point count', async () => {
    // A reader whose "header" covers only the middle of the scene and announces half its points (real files
    // do lie): every point outside must still land in its own cell, none clamped to the announced bounds.
    const [sx, sy, sz] = s.info.scale, [ox, oy, oz] = s.info.offset;
    let lo = [Infinity, Infinity], hi = [-Infinity, -Infinity];
    for (let i = 0; i < n; i++) {
      const x = s.coords.x[i] * sx + ox, y = s.coords.y[i] * sy + oy;
      lo = [Math.min(lo[0], x), Math.min(lo[1], y)]; hi = [Math.max(hi[0], x), Math.max(hi[1], y)];
    }
    const q = (a: number, b: number) => a + (b - a) / 4;
    const got = { cls: new Uint8Array(n), orig: new Uint8Array(n), hag: new Float32Array(n) };
    const registry = builtinRegistry();
    registry.register(defineNode({
      type: 'test.scene', kind: 'reader', description: 'the generated scene with lying bounds', inputs: {}, outputs: { out: 'points' }, requires: [], produces: [],
      options: z.object({}).strict(),
      create: () => ({
        open: (): Record<string, StreamInfo> => ({ out: {
          pointCount: n >> 1, scale: s.info.scale, offset: s.info.offset, min: [q(lo[0], hi[0]), q(lo[1], hi[1]), oz], max: [q(hi[0], lo[0]), q(hi[1], lo[1]), oz + 1],
          dimensions: [{ name: 'classification', type: 'u8' }], pointFormat: 0, crs: { source: 'none' }, source: { kind: 'derived', from: 'test' },
        } }),
        async run(io) {
          for (let a = 0, seq = 0; a < n; a += io.maxPackagePoints, seq++) {
            const e = Math.min(n, a + io.maxPackagePoints);
            await io.emit({ seq, start: a, count: e - a, X: s.coords.x.slice(a, e), Y: s.coords.y.slice(a, e), Z: s.coords.z.slice(a, e), attributes: { classification: s.cls.slice(a, e) } });
          }
        },
      }),
    }) as never);
    registry.register(defineNode({
      type: 'test.capture', kind: 'writer', description: 'keeps the columns', inputs: { in: 'points' }, outputs: {}, requires: [], produces: [],
      options: z.object({}).strict(),
      create: () => ({
        open: () => ({}),
        async run(io) {
          for await (const p of io.input()) {
            got.cls.set(p.attributes.classification as Uint8Array, p.start);
            got.orig.set(p.attributes.originalClassification as Uint8Array, p.start);
            got.hag.set(p.attributes.HeightAboveGround as Float32Array, p.start);
          }
        },
      }),
    }) as never);
    const nodes = [{ id: 'src', type: 'test.scene' }, { id: 'ground', type: 'filters.ground' }, { id: 'hag', type: 'filters.hag' }, { id: 'sink', type: 'test.capture' }];
    const st = await runPlan(nodes, { registry, maxPackagePoints: 2_500, memoryBudget: 1 << 20 });
    const want = groundFilter(s.coords, { exclude: s.exclude });
    expect(st.results.ground.ground).toBe(want.stats.ground);
    expect(st.results.ground.cells).toBe(want.stats.cells);
    expect(st.results.ground.spilledBytes as number).toBeGreaterThan(0);
    const cls = s.cls.map((k, i) => (s.exclude[i] ? k : want.ground[i] ? 2 : 1));
    expect(got.cls).toEqual(cls);
    expect(got.orig).toEqual(s.cls);
    expect(got.hag).toEqual(heightAboveGround(s.coords, cls.map((k) => (k === 2 ? 1 : 0))).hag);
  });
});

describe('very sparse data, voids and long strips: cost follows the points, not the bounding box', () => {
  it('mvk-thin (6,280 points over 5 × 5 km in US feet) runs through filters.ground and filters.hag on cells sized by its spacing and finds its labelled ground', async () => {
    // One point per ~370 m²: with 1 m cells the ground raster alone had 2.3 M cells and took 10 s.
    const file = sharedData('pdal/mvk-thin.las');
    const out = path.join(tmp, 'mvk.las');
    const st = await runPlan(groundPlan(file, out));
    expect(st.results.ground.cell).toBe(4); // 20 m point spacing: 4 m cells, 16 × fewer
    expect(st.results.ground.cells as number).toBeLessThan(200_000);
    const { cls, orig, hag } = await readColumns(out);
    let lab = 0, hit = 0;
    for (let i = 0; i < cls.length; i++) if (orig[i] === 2) { lab++; if (cls[i] === 2) hit++; }
    expect(hit / lab).toBeGreaterThan(0.85);
    expect(hag.every((h) => Number.isFinite(h))).toBe(true);
  }, 60_000);

  it('a 20 km diagonal corridor is computed in tiles over its band, not its 200 km² box', () => {
    // Before: one raster over the box, 14.1 × 14.1 km = 200 M cells (~10 GB at SMRF's peak).
    const c = corridor({ length: 20_000, width: 20, density: 0.25 });
    const n = c.x.length;
    const r = groundFilter(c);
    expect(r.stats.pieces).toBeGreaterThan(20);
    // The band within the opening's reach of the points: ~20 km × 150 m.
    expect(r.stats.cells).toBeLessThan(20_000 * 200);
    expect(r.stats.rasterBytes).toBeLessThan(300 * 2 ** 20);
    let tp = 0, fp = 0, fn = 0;
    for (let i = 0; i < n; i++) { const t = c.cls[i] === 2, p = r.ground[i] === 1; if (t && p) tp++; else if (p) fp++; else if (t) fn++; }
    expect((2 * tp) / (2 * tp + fp + fn)).toBeGreaterThan(0.99);
    const { hag } = heightAboveGround(c, r.ground);
    let bad = 0;
    for (let i = 0; i < n; i++) if (!(Math.abs(hag[i] - (c.cls[i] === 6 ? 6 : 0)) < 0.3)) bad++;
    expect(bad).toBeLessThan(n * 0.005);
  }, 180_000);

  it('tiles do not depend on the order of the batches (4 km corridor: an 8 M-cell box, computed in tiles)', () => {
    const c = corridor({ length: 4_000, width: 20, density: 0.25, seed: 2 });
    const n = c.x.length, cut = Math.floor(n / 3);
    const r = groundFilter(c);
    expect(r.stats.pieces).toBeGreaterThan(1);
    const part = (a: number, e: number) => ({ ...c, x: c.x.subarray(a, e), y: c.y.subarray(a, e), z: c.z.subarray(a, e) });
    const g = new GroundRaster();
    g.add(part(cut, n)); g.add(part(0, cut));
    const s = g.surface();
    const again = new Uint8Array(n);
    again.set(s.classify(part(cut, n)), cut); again.set(s.classify(part(0, cut)), 0);
    expect(again).toEqual(r.ground);
    expect(s.stats).toEqual(r.stats);
  }, 60_000);

  it('a large void (a lake without returns) is left out of the computation, and the ground around it is found', () => {
    // 640 × 640 m at 0.3 pts/m² with a 400 × 400 m hole in the middle.
    const xs: number[] = [], ys: number[] = [], zs: number[] = [];
    let s = 7;
    const rnd = () => ((s = (Math.imul(s, 1664525) + 1013904223) >>> 0) / 2 ** 32);
    for (let t = 0; t < 640 * 640 * 0.3; t++) {
      const x = rnd() * 640, y = rnd() * 640;
      if (x > 120 && x < 520 && y > 120 && y < 520) continue;
      xs.push(x); ys.push(y); zs.push(50 + 0.01 * x + 2 * Math.sin(y / 60));
    }
    const r = groundFilter({ x: Float64Array.from(xs), y: Float64Array.from(ys), z: Float64Array.from(zs) });
    expect(r.stats.cell).toBe(1);
    // The void's interior beyond the opening's reach (36 m, in 16-cell units) is not computed.
    expect(r.stats.cells).toBeLessThan(r.grid.nx * r.grid.ny - 250 * 250);
    expect(r.stats.ground).toBe(xs.length);
  }, 60_000);
});
