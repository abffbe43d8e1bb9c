/**
 * Change detection as pipeline nodes (issue 13): pipelines/change-detection.json on a generated two-epoch
 * scene against its known changes (packages/scene sceneChanges), through the engine and the CLI; results
 * identical for any package size, worker count and memory budget; named errors for epochs that do not
 * overlap, different CRSs and missing attributes; the same site in US feet; filters.m3c2 on the real Autzen pair equal to
 * packages/change's m3c2; filters.c2c equal to exact nearest neighbours; the plan as an OGC process on
 * stored datasets, its regions served with the layer.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { c2c, m3c2 } from '@vantage/change';
import { createPointWriter, openPointFile, type CrsInfo } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { Engine, builtinRegistry } from '@vantage/pipeline';
import { CRS_WKT_32632, describeScene, generateScene, pointInPolygon, sceneChanges, sceneTruth, type SceneOptions } from '@vantage/scene';
import { createServer } from '@vantage/server';
import { REPO_ROOT, sharedData } from './data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-change-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const plan = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'pipelines/change-detection.json'), 'utf8'));

/** 400 k points on 300 m × 300 m (4.4 points/m², half the demo's density): all four kinds of change. */
const SITE: SceneOptions = { points: 400_000, extent: 300, seed: 1 };
/** A small site for the runs that are repeated (a demolished building). */
const SMALL: SceneOptions = { points: 80_000, extent: 150, seed: 2 };

/** Both epochs of a scene as LAS files, written as `vantage generate --epochs 2` writes them. */
async function writeEpochs(o: SceneOptions, name: string, crs?: CrsInfo): Promise<[string, string]> {
  const files: string[] = [];
  for (const epoch of [1, 2] as const) {
    const file = path.join(tmp, `${name}-epoch${epoch}.las`);
    const sc = describeScene({ ...o, epoch });
    const w = await createPointWriter(file, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: epoch === 2 && crs ? crs : { ...sc.crs, source: 'wkt' } });
    for (const c of generateScene({ ...o, epoch })) await w.writeChunk(c);
    await w.close();
    files.push(file);
  }
  return files as [string, string];
}

/** The plan with the files set, as `--set before.path=… --set after.path=… --set write.path=…` sets them. */
function filePlan(before: string, after: string, out: string, settings: Record<string, unknown> = {}, m3c2Options: Record<string, unknown> = {}) {
  const p = structuredClone(plan);
  const node = (id: string) => p.nodes.find((n: { id: string }) => n.id === id);
  node('before').options.path = before;
  node('after').options.path = after;
  node('write').options.path = out;
  Object.assign(node('m3c2').options, m3c2Options);
  p.settings = settings;
  return p;
}

async function run(p: unknown, opts: { threads?: number; memoryBudget?: number } = {}) {
  const engine = new Engine({ registry: builtinRegistry(), threads: opts.threads ?? 2, memoryBudget: opts.memoryBudget });
  try {
    return await engine.start(p).done;
  } finally {
    await engine.close();
  }
}

interface Result { x: Float64Array; y: Float64Array; distance: Float32Array; lod: Float32Array; significant: Uint8Array; region: Uint32Array; extra: string[] }
async function readResult(file: string): Promise<Result> {
  const r = await openPointFile(file);
  const h = r.header, n = h.pointCount;
  const out: Result = {
    x: new Float64Array(n), y: new Float64Array(n), distance: new Float32Array(n), lod: new Float32Array(n),
    significant: new Uint8Array(n), region: new Uint32Array(n), extra: h.extraBytes.map((e) => e.name),
  };
  let k = 0;
  for await (const c of r.chunks()) {
    for (let i = 0; i < c.count; i++, k++) { out.x[k] = c.X[i] * h.scale[0] + h.offset[0]; out.y[k] = c.Y[i] * h.scale[1] + h.offset[1]; }
    out.distance.set(c.attributes.change_distance as Float32Array, k - c.count);
    out.lod.set(c.attributes.change_lod95 as Float32Array, k - c.count);
    out.significant.set(c.attributes.change_significant as Uint8Array, k - c.count);
    if (c.attributes.change_region) out.region.set(c.attributes.change_region as Uint32Array, k - c.count);
  }
  await r.close();
  return out;
}

const polygonArea = (p: [number, number][]) => {
  let a = 0;
  for (let k = 0, m = p.length - 1; k < p.length; m = k++) a += p[m][0] * p[k][1] - p[k][0] * p[m][1];
  return Math.abs(a / 2);
};

const median = (v: number[]) => { const s = [...v].sort((a, b) => a - b); return s[s.length >> 1]; };

describe('change-detection.json on a generated two-epoch scene', () => {
  let epochs: [string, string];
  let res: Result;
  let regions: any;
  let summary: Awaited<ReturnType<typeof run>>;
  const truth = sceneChanges(SITE);
  const out = path.join(tmp, 'site-change.las');

  beforeAll(async () => {
    epochs = await writeEpochs(SITE, 'site');
    summary = await run(filePlan(epochs[0], epochs[1], out));
    res = await readResult(out);
    regions = JSON.parse(fs.readFileSync(path.join(tmp, 'site-change.geojson'), 'utf8'));
  }, 240_000);

  it('writes every point of epoch 1 with change_distance, change_lod95, change_significant (extra bytes) and OUT.geojson beside', () => {
    expect(truth.map((t) => t.kind).sort()).toEqual(['building-demolished', 'building-new', 'stockpile', 'trees-felled']);
    expect(res.x.length).toBe(SITE.points);
    expect(res.extra).toEqual(expect.arrayContaining(['change_distance', 'change_lod95', 'change_significant', 'change_region']));
    expect(summary.results.write.products).toEqual({ regions: path.join(tmp, 'site-change.geojson') });
    expect(regions.type).toBe('FeatureCollection');
    expect(regions.crs.properties.name).toBe('urn:ogc:def:crs:EPSG::32632');
    // One automatic configuration, from the data: ~30 points per cylinder at 4.4 points/m².
    const p = summary.results.m3c2.parameters as Record<string, number>;
    expect(p.cylinderRadius).toBeGreaterThan(1.2);
    expect(p.cylinderRadius).toBeLessThan(2);
    expect(p.halfLength).toBeGreaterThan(20); // the tallest building, measured over its whole height
    expect(p.registrationError).toBeGreaterThan(0);
    expect(p.registrationError).toBeLessThan(0.05);
  });

  it('finds every known change with its sign and size', () => {
    const tr = sceneTruth({ ...SITE, epoch: 1 }), tr2 = sceneTruth({ ...SITE, epoch: 2 });
    for (const t of truth) {
      const poly = t.core ?? t.polygon;
      let n = 0, pos = 0, neg = 0;
      const d: number[] = [];
      for (let i = 0; i < res.x.length; i++) {
        if (!pointInPolygon(res.x[i], res.y[i], poly)) continue;
        n++;
        if (res.significant[i]) { if (res.distance[i] > 0) pos++; else neg++; d.push(res.distance[i]); }
      }
      expect(n, t.id).toBeGreaterThan(200);
      const rose = t.kind === 'stockpile' || t.kind === 'building-new';
      const [right, wrong] = rose ? [pos, neg] : [neg, pos];
      // Felled trees: the ground returns under the crowns did not change; the crowns did.
      expect(right / n, `${t.id}: share of points significant with the right sign`).toBeGreaterThan(t.kind === 'trees-felled' ? 0.25 : 0.85);
      expect(wrong / n, `${t.id}: wrong sign`).toBeLessThan(0.01);
      const m = median(d);
      if (t.kind === 'stockpile') expect(Math.abs(m - t.expectedDz!), 'stockpile dz').toBeLessThan(0.1);
      const [cx, cy] = [poly.reduce((a, q) => a + q[0], 0) / poly.length, poly.reduce((a, q) => a + q[1], 0) / poly.length];
      if (t.kind === 'building-new' || t.kind === 'building-demolished') {
        // The building's height over the ground: between its eaves and its ridge.
        const b = (t.kind === 'building-new' ? tr2 : tr).buildingAt(cx, cy)!;
        expect(b, t.id).not.toBeNull();
        expect(Math.abs(m), `${t.id} height`).toBeGreaterThan(0.9 * (b.eaveZ - b.baseZ));
        expect(Math.abs(m), `${t.id} height`).toBeLessThan(b.ridgeZ - b.baseZ + 0.5);
      }
      // Its regions: the right sign, about its area, the volume on the right side.
      const hits = regions.features.filter((f: any) => {
        const [x0, y0, x1, y1] = f.bbox;
        return !(x1 < t.bbox.min[0] || x0 > t.bbox.max[0] || y1 < t.bbox.min[1] || y0 > t.bbox.max[1]);
      });
      const main = hits.filter((f: any) => f.properties.sign === (rose ? 1 : -1));
      const area = main.reduce((a: number, f: any) => a + f.properties.area, 0);
      const truthArea = polygonArea(t.polygon), boxArea = (t.bbox.max[0] - t.bbox.min[0]) * (t.bbox.max[1] - t.bbox.min[1]);
      expect(area / truthArea, `${t.id} region area / truth`).toBeGreaterThan(t.kind === 'trees-felled' ? 0.25 : 0.7);
      // At most the box of every point that can differ (walls and the ground they hid count too).
      expect(area, `${t.id} region area`).toBeLessThan(boxArea);
      for (const f of main) expect(rose ? f.properties.volumeGained : f.properties.volumeLost).toBeGreaterThan(0);
      expect(hits.length - main.length, `${t.id}: regions of the other sign`).toBeLessThanOrEqual(1);
      if (t.kind === 'stockpile') {
        const vol = main.reduce((a: number, f: any) => a + f.properties.volumeGained, 0);
        // Pile: flat top ≈ expectedDz over its core, slopes at 0.8: the volume lies between the top's prism and the base's.
        expect(vol).toBeGreaterThan(polygonArea(t.core!) * t.expectedDz!);
        expect(vol).toBeLessThan(truthArea * t.expectedDz!);
      }
    }
  });

  it('flags at most 1 % of the unchanged area', () => {
    const inAny = (x: number, y: number) => truth.some((t) => x >= t.bbox.min[0] && x <= t.bbox.max[0] && y >= t.bbox.min[1] && y <= t.bbox.max[1]);
    let n = 0, sig = 0;
    for (let i = 0; i < res.x.length; i++) if (!inAny(res.x[i], res.y[i])) { n++; sig += res.significant[i]; }
    expect(sig / n).toBeLessThan(0.01);
    const unchangedArea = SITE.extent! ** 2 - truth.reduce((a, t) => a + (t.bbox.max[0] - t.bbox.min[0]) * (t.bbox.max[1] - t.bbox.min[1]), 0);
    let falseArea = 0;
    for (const f of regions.features) {
      const [x0, y0, x1, y1] = f.bbox;
      if (!truth.some((t) => !(x1 < t.bbox.min[0] || x0 > t.bbox.max[0] || y1 < t.bbox.min[1] || y0 > t.bbox.max[1]))) falseArea += f.properties.area;
    }
    expect(falseArea / unchangedArea).toBeLessThan(0.01);
    // Every region point is significant with its region's sign.
    const sign = new Map<number, number>(regions.features.map((f: any) => [f.id, f.properties.sign]));
    for (let i = 0; i < res.x.length; i++) {
      if (!res.region[i]) continue;
      expect(res.significant[i]).toBe(1);
      expect(Math.sign(res.distance[i])).toBe(sign.get(res.region[i]));
    }
  });

  it('filters.c2c over several tiles equals exact nearest neighbours', async () => {
    const out = path.join(tmp, 'site-c2c.las');
    const s = await run(c2cPlan(epochs[0], epochs[1], out));
    expect(s.results.c2c.tiles).toBeGreaterThan(1);
    const ref = c2c(await loadXyz(epochs[1]), await loadXyz(epochs[0])).distance;
    const got = await c2cOf(out);
    expect(got.length).toBe(ref.length);
    // The node's coordinates are relative to an origin: the last float64 digits differ, nothing more
    // (a neighbour missed at a tile edge would be centimetres off).
    let worst = 0;
    for (let i = 0; i < ref.length; i++) worst = Math.max(worst, Math.abs(got[i] - ref[i]) - Math.abs(Math.fround(ref[i]) - ref[i]));
    expect(worst).toBeLessThan(1e-6);
  }, 120_000);

  it('runs from the CLI with the documented --set lines, with the same results', () => {
    const cliOut = path.join(tmp, 'cli-change.las');
    const r = spawnSync(process.execPath, [cli, 'run', 'pipelines/change-detection.json', '--set', `before.path=${epochs[0]}`, '--set', `after.path=${epochs[1]}`, '--set', `write.path=${cliOut}`, '--json'],
      { encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26, timeout: 300_000, killSignal: 'SIGKILL' });
    expect(r.stderr).not.toMatch(/Error/);
    expect(r.status).toBe(0);
    expect(fs.readFileSync(path.join(tmp, 'cli-change.geojson'), 'utf8')).toBe(fs.readFileSync(path.join(tmp, 'site-change.geojson'), 'utf8'));
    return readResult(cliOut).then((c) => {
      expect(Buffer.from(c.distance.buffer).equals(Buffer.from(res.distance.buffer))).toBe(true);
      expect(Buffer.from(c.significant.buffer).equals(Buffer.from(res.significant.buffer))).toBe(true);
    });
  }, 300_000);
});

describe('determinism', () => {
  it('gives identical points and regions for any package size, worker count and memory budget', async () => {
    const [e1, e2] = await writeEpochs(SMALL, 'small');
    const runs = [
      { settings: { maxPackagePoints: 1 << 18 }, threads: 2 },
      { settings: { maxPackagePoints: 3_001, workers: 1 }, threads: 1 },
      { settings: { maxPackagePoints: 17_000 }, threads: 2, memoryBudget: 4 << 20 },
    ];
    const seen: { bytes: Buffer[]; regions: string }[] = [];
    for (const [k, r] of runs.entries()) {
      const out = path.join(tmp, `det-${k}.las`);
      await run(filePlan(e1, e2, out, r.settings), { threads: r.threads, memoryBudget: r.memoryBudget });
      const x = await readResult(out);
      seen.push({ bytes: [x.distance, x.lod, x.significant, x.region].map((a) => Buffer.from(a.buffer)), regions: fs.readFileSync(path.join(tmp, `det-${k}.geojson`), 'utf8') });
    }
    // The small site has significant changes, so the comparison compares something.
    expect(JSON.parse(seen[0].regions).features.length).toBeGreaterThan(0);
    for (const s of seen.slice(1)) {
      s.bytes.forEach((b, i) => expect(b.equals(seen[0].bytes[i]), `column ${i}`).toBe(true));
      expect(s.regions).toBe(seen[0].regions);
    }
  }, 240_000);
});

describe('units from the CRS', () => {
  it('the same site in US survey feet gives the same change, in feet, with the same regions in m²', async () => {
    const [m1, m2] = await writeEpochs(SMALL, 'metres');
    const FT = 1200 / 3937;
    const wkt = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'node_modules/epsg-index/s/2903.json'), 'utf8')).wkt as string;
    // The epochs' coordinates in US survey feet (a feet CRS tag; the site itself is the metric one).
    const feet: string[] = [];
    for (const f of [m1, m2]) {
      const r = await openPointFile(f);
      const h = r.header;
      const out = f.replace('.las', '-ft.las');
      const off: [number, number, number] = [Math.round(h.offset[0] / FT), Math.round(h.offset[1] / FT), 0];
      const w = await createPointWriter(out, { pointFormat: h.pointFormat, version: '1.4', scale: [0.001, 0.001, 0.001], offset: off, crs: { source: 'wkt', wkt, epsg: 2903 } });
      for await (const c of r.chunks()) {
        const conv = (a: Int32Array, k: number) => Int32Array.from(a, (v) => Math.round(((v * h.scale[k] + h.offset[k]) / FT - off[k]) / 0.001));
        await w.writeChunk({ ...c, X: conv(c.X, 0), Y: conv(c.Y, 1), Z: conv(c.Z, 2) });
      }
      await w.close();
      await r.close();
      feet.push(out);
    }
    const sm = await run(filePlan(m1, m2, path.join(tmp, 'metres-change.las')));
    const sf = await run(filePlan(feet[0], feet[1], path.join(tmp, 'feet-change.las')));
    const pm = sm.results.m3c2.parameters as Record<string, number>, pf = sf.results.m3c2.parameters as Record<string, number>;
    expect(sf.results.m3c2.units).toEqual({ horizontal: 'US survey foot', vertical: 'US survey foot' });
    for (const k of ['cylinderRadius', 'normalRadius', 'halfLength']) expect(pf[k] * FT, k).toBeCloseTo(pm[k], 2);
    const rm = JSON.parse(fs.readFileSync(path.join(tmp, 'metres-change.geojson'), 'utf8')).features;
    const rf = JSON.parse(fs.readFileSync(path.join(tmp, 'feet-change.geojson'), 'utf8')).features;
    const big = (fs: any[]) => fs.filter((f) => f.properties.area_m2 > 20);
    expect(big(rf).length).toBe(big(rm).length);
    expect(big(rm).length).toBeGreaterThan(0);
    big(rm).forEach((f: any, i: number) => {
      const g = big(rf)[i];
      expect(g.properties.sign).toBe(f.properties.sign);
      expect(g.properties.area_m2 / f.properties.area_m2).toBeGreaterThan(0.9);
      expect(g.properties.area_m2 / f.properties.area_m2).toBeLessThan(1.1);
      expect(g.properties.meanDistance * FT).toBeCloseTo(f.properties.meanDistance, 0);
      const vol = (x: any) => x.properties.volumeGained_m3 + x.properties.volumeLost_m3;
      expect(vol(g) / vol(f)).toBeGreaterThan(0.85);
      expect(vol(g) / vol(f)).toBeLessThan(1.15);
    });
  }, 120_000);
});

describe('errors name the node and the field', () => {
  let small: [string, string];
  beforeAll(async () => { small = await writeEpochs(SMALL, 'err'); }, 60_000);

  it('refuses epochs that do not overlap', async () => {
    const [far] = await writeEpochs({ ...SMALL, origin: [600000, 5400000] }, 'far');
    await expect(run(filePlan(small[0], far, path.join(tmp, 'x.las')))).rejects.toThrow(/node m3c2 \(filters\.m3c2\): the epochs do not overlap: input "before" covers x 500000.*input "after" x 600000/);
  });

  it('refuses epochs in different CRSs', async () => {
    const wkt = CRS_WKT_32632.replace('zone 32N', 'zone 33N').replace('"central_meridian",9', '"central_meridian",15').replace('"EPSG","32632"', '"EPSG","32633"');
    const [, other] = await writeEpochs(SMALL, 'crs', { source: 'wkt', wkt, epsg: 32633 });
    await expect(run(filePlan(small[0], other, path.join(tmp, 'x.las')))).rejects.toThrow(/node m3c2 \(filters\.m3c2\): input "before" is in EPSG:32632 and input "after" in EPSG:32633: both epochs must be in one CRS/);
  });

  it('refuses regions of points without change attributes', async () => {
    const p = {
      nodes: [{ id: 'read', type: 'readers.las', options: { path: small[0] } }, { id: 'regions', type: 'filters.changeregions' }, { id: 'write', type: 'writers.las', options: { path: path.join(tmp, 'x.las') } }],
      connections: [{ from: 'read', to: 'regions' }, { from: 'regions', to: 'write' }],
    };
    await expect(run(p)).rejects.toThrow(/node regions \(filters\.changeregions\) needs attributes change_distance, change_significant on input "in"/);
    expect(fs.existsSync(path.join(tmp, 'x.las'))).toBe(false);
    expect(fs.existsSync(path.join(tmp, 'x.geojson'))).toBe(false);
  });
});

/** A LAS file's points as interleaved real xyz. */
async function loadXyz(file: string): Promise<Float64Array> {
  const f = await openPointFile(file);
  const { scale: s, offset: o } = f.header;
  const out = new Float64Array(3 * f.header.pointCount);
  let n = 0;
  for await (const c of f.chunks()) for (let i = 0; i < c.count; i++, n++) out.set([c.X[i] * s[0] + o[0], c.Y[i] * s[1] + o[1], c.Z[i] * s[2] + o[2]], 3 * n);
  await f.close();
  return out;
}

/** readers → filters.c2c → writers.las. */
const c2cPlan = (before: string, after: string, out: string) => ({
  nodes: [
    { id: 'before', type: 'readers.las', options: { path: before } }, { id: 'after', type: 'readers.las', options: { path: after } },
    { id: 'c2c', type: 'filters.c2c' }, { id: 'write', type: 'writers.las', options: { path: out } },
  ],
  connections: [{ from: 'before', to: 'c2c.before' }, { from: 'after', to: 'c2c.after' }, { from: 'c2c', to: 'write' }],
});

async function c2cOf(file: string): Promise<Float32Array> {
  const f = await openPointFile(file);
  const got = new Float32Array(f.header.pointCount);
  let k = 0;
  for await (const c of f.chunks()) { got.set(c.attributes.c2c_distance as Float32Array, k); k += c.count; }
  await f.close();
  return got;
}

describe('the real Autzen epochs (shared/data/change)', () => {
  const e1f = sharedData('change/autzen-bmx-2010.las'), e2f = sharedData('change/autzen-bmx-2023.las');

  it('filters.m3c2 on every point gives packages/change\'s m3c2 (PDAL\'s parameters, CloudCompare\'s LoD)', async () => {
    const opts = { cylinderRadius: 2.890432, halfLength: 5.5, normalRadius: 1.390432 };
    const out = path.join(tmp, 'autzen.las');
    const s = await run(filePlan(e1f, e2f, out, {}, { ...opts, cores: 'all', registrationError: 0 }));
    const got = await readResult(out);
    const [e1, e2] = [await loadXyz(e1f), await loadXyz(e2f)];
    const ref = m3c2(e1, e2, e1, opts);
    let compared = 0;
    for (let i = 0; i < ref.distance.length; i++) {
      expect(Number.isNaN(got.distance[i]), `point ${i} defined`).toBe(Number.isNaN(ref.distance[i]));
      if (Number.isNaN(ref.distance[i])) continue;
      // float32 extra bytes of the same float64 result (coordinates relative to an origin: last-digit differences).
      expect(Math.abs(got.distance[i] - ref.distance[i]), `point ${i} distance`).toBeLessThan(1e-5 * Math.max(1, Math.abs(ref.distance[i])));
      if (!Number.isNaN(ref.lod95[i])) expect(Math.abs(got.lod[i] - ref.lod95[i])).toBeLessThan(1e-5);
      if (Math.abs(Math.abs(ref.distance[i]) - ref.lod95[i]) > 1e-6) expect(got.significant[i]).toBe(ref.significant[i]);
      compared++;
    }
    expect(compared).toBeGreaterThan(700);
    // Metre positions, US-feet heights: said, not hidden.
    expect(s.results.m3c2.units).toEqual({ horizontal: 'metre', vertical: 'US survey foot' });
    expect(String(s.results.m3c2.warnings)).toMatch(/units differ/);
  });

  it('filters.c2c equals exact nearest neighbours', async () => {
    await run(c2cPlan(e1f, e2f, path.join(tmp, 'c2c.las')));
    const got = await c2cOf(path.join(tmp, 'c2c.las'));
    const ref = c2c(await loadXyz(e2f), await loadXyz(e1f)).distance;
    expect(got.length).toBe(ref.length);
    ref.forEach((d, i) => expect(got[i]).toBe(Math.fround(d)));
  });
});

/** One HTTP request with a JSON body (or none), the reply's body parsed as JSON when it is. */
function httpJson(port: number, method: string, p: string, token?: string, body?: unknown) {
  return new Promise<{ status: number; body: any; type?: string }>((resolve, reject) => {
    const payload = body === undefined ? undefined : Buffer.from(JSON.stringify(body));
    const headers: Record<string, string> = token ? { authorization: `Bearer ${token}` } : {};
    if (payload) Object.assign(headers, { 'content-type': 'application/json', 'content-length': String(payload.length) });
    const r = http.request({ host: '127.0.0.1', port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => { const t = Buffer.concat(chunks).toString(); let b: any = t; try { b = JSON.parse(t); } catch { /* text */ } resolve({ status: res.statusCode!, body: b, type: res.headers['content-type'] }); });
    });
    r.on('error', reject);
    r.end(payload);
  });
}

describe('change-detection.json as an OGC process on stored datasets', () => {
  it('stores layer "change" on epoch 1 with its regions, served with the layer\'s rights', async () => {
    const [e1, e2] = await writeEpochs(SMALL, 'ogc');
    const storeDir = path.join(tmp, 'store');
    await ingest(storeDir, [e1], { id: 'epoch1', maxLeafPoints: 20_000, workers: 1 });
    await ingest(storeDir, [e2], { id: 'epoch2', maxLeafPoints: 20_000, workers: 1 });
    const vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [path.join(REPO_ROOT, 'pipelines')], pipelineThreads: 2 });
    const srv = await vs.listen(0, '127.0.0.1');
    try {
      const owner = await vs.access.users.create({ username: 'owner', password: 'owner password 42', role: 'user' });
      const token = (await vs.access.users.createToken(owner.id, 'test')).token;
      for (const id of ['epoch1', 'epoch2']) await vs.access.datasets.set(id, { owner: owner.id, public: false });
      const req = (method: string, p: string, body?: unknown, auth = true) => httpJson(srv.port, method, p, auth ? token : undefined, body);
      const exec = await req('POST', '/processes/change-detection/execution', {
        inputs: { 'before.dataset': 'epoch1', 'after.dataset': 'epoch2', 'write.layer': 'change' },
      });
      expect(exec.status, JSON.stringify(exec.body)).toBe(200);
      const store = vs.store;
      {
        const layer = store.getLayer('epoch1', 'change')!;
        expect(layer.attributes.map((a) => a.name)).toEqual(expect.arrayContaining(['change_distance', 'change_lod95', 'change_significant', 'change_region']));
        expect(layer.products).toEqual([{ name: 'regions', file: 'regions.geojson', mediaType: 'application/geo+json' }]);
        const ds = await req('GET', '/api/datasets/epoch1');
        const listed = ds.body.layers.find((l: any) => l.name === 'change');
        expect(listed.regions).toBe(`/api/datasets/epoch1/v/${layer.version}/layers/change/regions`);
        const got = await req('GET', listed.regions);
        expect(got.status).toBe(200);
        expect(got.type).toMatch(/application\/geo\+json/);
        expect(got.body).toEqual(JSON.parse(fs.readFileSync(path.join(store.layerDir(layer), 'regions.geojson'), 'utf8')));
        expect(got.body.features.length).toBeGreaterThan(0);
        // Same rights as the layer: a private dataset's regions do not exist for others.
        expect((await req('GET', listed.regions, undefined, false)).status).toBe(404);
        expect((await req('GET', `/api/datasets/epoch2/v/${layer.version}/layers/change/regions`)).body.error.code).toBe('layer_not_found');
      }
    } finally {
      await srv.close();
    }
  }, 240_000);

  it('needs view on epoch 2 and edit on epoch 1 only (the layer goes to the dataset "before" was read from)', async () => {
    const [e1, e2] = await writeEpochs(SMALL, 'rights');
    const storeDir = path.join(tmp, 'store-rights');
    await ingest(storeDir, [e1], { id: 'epoch1', maxLeafPoints: 20_000, workers: 1 });
    await ingest(storeDir, [e2], { id: 'epoch2', maxLeafPoints: 20_000, workers: 1 });
    const vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [path.join(REPO_ROOT, 'pipelines')], pipelineThreads: 2 });
    const srv = await vs.listen(0, '127.0.0.1');
    try {
      const a = vs.access;
      const owner = await a.users.create({ username: 'owner', password: 'owner password 42', role: 'user' });
      const analyst = await a.users.create({ username: 'analyst', password: 'analyst password 42', role: 'user' });
      const viewer = await a.users.create({ username: 'viewer', password: 'viewer password 42', role: 'user' });
      for (const id of ['epoch1', 'epoch2']) await a.datasets.set(id, { owner: owner.id, public: false });
      await a.datasets.grant('epoch1', analyst.id, 'edit', owner.id);
      await a.datasets.grant('epoch2', analyst.id, 'view', owner.id);
      for (const id of ['epoch1', 'epoch2']) await a.datasets.grant(id, viewer.id, 'view', owner.id);
      const exec = async (user: { id: string }, layer: string) => httpJson(srv.port, 'POST', '/processes/change-detection/execution', (await a.users.createToken(user.id, 'test')).token, {
        inputs: { 'before.dataset': 'epoch1', 'after.dataset': 'epoch2', 'write.layer': layer },
      });
      const ok = await exec(analyst, 'change');
      expect(ok.status, JSON.stringify(ok.body)).toBe(200);
      expect(vs.store.getLayer('epoch1', 'change')).toBeTruthy();
      expect(vs.store.getLayer('epoch2', 'change')).toBeFalsy();
      // View on epoch 1 is not enough to store a layer into it.
      const refused = await exec(viewer, 'change2');
      expect(refused.status).toBe(403);
      expect(refused.body.detail).toMatch(/dataset "epoch1" needs edit rights/);
      expect(vs.store.getLayer('epoch1', 'change2')).toBeFalsy();
    } finally {
      await srv.close();
    }
  }, 240_000);
});
