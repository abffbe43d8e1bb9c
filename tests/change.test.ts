// Change detection (issue 13): C2C and M3C2 of packages/change against the real references in
// shared/data/change (CloudCompare's and PDAL's M3C2 on two Autzen epochs), change.wasm (the M3C2 tile
// kernel the pipeline runs) against that TypeScript, and the ISPRS filter metrics.
import { readFileSync } from 'node:fs';
import { describe, expect, it } from 'vitest';
import { openPointFile } from '@vantage/las';
import { buildGrid, c2c, filterConfusion, filterMetrics, loadChangeKernel, m3c2, m3c2Tile, nearest, normalsAt, voxelCores, type TileTask } from '@vantage/change';
import { describeScene, generateScene } from '@vantage/scene';
import { sharedData } from './data.ts';
import { rng } from './random.ts';

/** A LAS file's points as interleaved real-world xyz. */
async function loadXyz(rel: string): Promise<Float64Array> {
  const f = await openPointFile(sharedData(rel));
  const { scale, offset } = f.header;
  const out = new Float64Array(3 * f.header.pointCount);
  let n = 0;
  for await (const c of f.chunks()) {
    for (let i = 0; i < c.count; i++, n++) {
      out[3 * n] = c.X[i] * scale[0] + offset[0];
      out[3 * n + 1] = c.Y[i] * scale[1] + offset[1];
      out[3 * n + 2] = c.Z[i] * scale[2] + offset[2];
    }
  }
  await f.close();
  return out.subarray(0, 3 * n);
}

/** A CSV with a quoted header row and numeric rows (`nan` reads as NaN). */
function readCsv(rel: string): { col: (name: string) => Float64Array; rows: number } {
  const [head, ...lines] = readFileSync(sharedData(rel), 'utf8').trim().split('\n');
  const names = head.split(',').map((s) => s.replace(/"/g, '').trim());
  const rows = lines.map((l) => l.split(',').map(Number));
  return {
    rows: rows.length,
    col: (name) => {
      const j = names.indexOf(name);
      if (j < 0) throw new Error(`${rel} has no column ${name}`);
      return Float64Array.from(rows, (r) => r[j]);
    },
  };
}

const interleave = (x: Float64Array, y: Float64Array, z: Float64Array): Float64Array => {
  const out = new Float64Array(3 * x.length);
  for (let i = 0; i < x.length; i++) { out[3 * i] = x[i]; out[3 * i + 1] = y[i]; out[3 * i + 2] = z[i]; }
  return out;
};

const epochs = async () => [await loadXyz('change/autzen-bmx-2010.las'), await loadXyz('change/autzen-bmx-2023.las')] as const;

describe('M3C2 against CloudCompare (autzen-bmx-cc.txt)', () => {
  it('with CloudCompare\'s normals gives its point counts, distances, LoD95 and significance at all 103 cores', async () => {
    const [e1, e2] = await epochs();
    expect([e1.length / 3, e2.length / 3]).toEqual([829, 687]);
    const cc = readCsv('change/autzen-bmx-cc.txt');
    expect(cc.rows).toBe(103);
    const cores = interleave(cc.col('X'), cc.col('Y'), cc.col('Z'));
    const normals = interleave(cc.col('NormalX'), cc.col('NormalY'), cc.col('NormalZ'));
    // CloudCompare's run: PDAL's verifyPoints parameters, no registration error, 5 points for statistics.
    const r = m3c2(e1, e2, cores, { cylinderRadius: 2.890432, halfLength: 5.5, registrationError: 0, normals });
    const n1 = cc.col('Npoints_cloud1'), n2 = cc.col('Npoints_cloud2'), dist = cc.col('M3C2 distance');
    const lod = cc.col('distance uncertainty'), sig = cc.col('significant change');
    const std1 = cc.col('STD_cloud1'), std2 = cc.col('STD_cloud2');
    let maxD = 0, maxL = 0, maxS = 0, compared = 0;
    for (let i = 0; i < cc.rows; i++) {
      expect([r.n1[i], r.n2[i]], `core ${i} counts`).toEqual([n1[i], n2[i]]);
      expect(r.significant[i], `core ${i} significance`).toBe(sig[i]);
      // Empty cylinders (n2 = 0) have no distance, too few points no LoD95: NaN in both.
      expect(Number.isNaN(r.distance[i]), `core ${i} distance defined`).toBe(Number.isNaN(dist[i]));
      expect(Number.isNaN(r.lod95[i]), `core ${i} LoD95 defined`).toBe(Number.isNaN(lod[i]));
      if (!Number.isNaN(dist[i])) maxD = Math.max(maxD, Math.abs(r.distance[i] - dist[i]));
      if (!Number.isNaN(lod[i])) { maxL = Math.max(maxL, Math.abs(r.lod95[i] - lod[i])); compared++; }
      if (!Number.isNaN(std2[i])) maxS = Math.max(maxS, Math.abs(r.std1[i] - std1[i]), Math.abs(r.std2[i] - std2[i]));
    }
    expect(compared).toBeGreaterThan(90);
    // The file's normals and values are rounded to 3 decimals: that is the whole remaining difference.
    expect(maxD).toBeLessThan(0.003);
    expect(maxL).toBeLessThan(0.002);
    expect(maxS).toBeLessThan(0.002);
  });
});

describe('M3C2 with its own normals against PDAL\'s test (autzen-bmx-cores.txt)', () => {
  it('reproduces PDAL\'s expected distances, uncertainties, std and counts at the 3 cores', async () => {
    const [e1, e2] = await epochs();
    const c = readCsv('change/autzen-bmx-cores.txt');
    const cores = interleave(c.col('X'), c.col('Y'), c.col('Z'));
    // PDAL's M3C2FilterTest test1 parameters.
    const r = m3c2(e1, e2, cores, { cylinderRadius: 10.4882815, halfLength: 2.763006, normalRadius: 5.24414 });
    [1.396, 0.670, 1.246].forEach((d, i) => expect(Math.abs(r.distance[i] - d), `distance ${i}`).toBeLessThan(0.001));
    [0.275, 0.140, 0.226].forEach((u, i) => expect(Math.abs(r.lod95[i] - u), `LoD95 ${i}`).toBeLessThan(0.001));
    expect(Array.from(r.significant)).toEqual([1, 1, 1]);
    expect([r.n1[0], r.n2[0]]).toEqual([118, 166]);
    expect(Math.abs(r.std1[0] - 0.732)).toBeLessThan(0.001);
    expect(Math.abs(r.std2[0] - 1.582)).toBeLessThan(0.001);
    for (let i = 0; i < 3; i++) {
      expect(Math.hypot(r.normals[3 * i], r.normals[3 * i + 1], r.normals[3 * i + 2])).toBeCloseTo(1, 12);
      expect(r.normals[3 * i + 2]).toBeGreaterThan(0); // oriented up
    }
  });
});

/** Brute-force nearest distances, the same arithmetic as the grid's. */
function bruteC2C(ref: Float64Array, cmp: Float64Array): Float64Array {
  const out = new Float64Array(cmp.length / 3);
  for (let i = 0; i < out.length; i++) {
    let best = Infinity;
    for (let j = 0; j < ref.length / 3; j++) {
      const dx = ref[3 * j] - cmp[3 * i], dy = ref[3 * j + 1] - cmp[3 * i + 1], dz = ref[3 * j + 2] - cmp[3 * i + 2];
      best = Math.min(best, dx * dx + dy * dy + dz * dz);
    }
    out[i] = Math.sqrt(best);
  }
  return out;
}

describe('C2C', () => {
  it('equals brute-force nearest neighbours on the two epochs, both ways', async () => {
    const [e1, e2] = await epochs();
    for (const [ref, cmp] of [[e1, e2], [e2, e1]] as const) {
      const r = c2c(ref, cmp);
      expect(Array.from(r.distance)).toEqual(Array.from(bruteC2C(ref, cmp)));
      for (let i = 0; i < r.nearest.length; i++) {
        const j = r.nearest[i];
        expect(Math.hypot(ref[3 * j] - cmp[3 * i], ref[3 * j + 1] - cmp[3 * i + 1], ref[3 * j + 2] - cmp[3 * i + 2])).toBeCloseTo(r.distance[i], 9);
      }
    }
  });

  it('is exact for clustered points and queries far outside the reference bounds', () => {
    const rand = rng(13);
    const ref = new Float64Array(3 * 2000);
    for (let i = 0; i < ref.length; i++) ref[i] = (i % 3 === 2 ? 0.01 : 1) * (rand() < 0.5 ? rand() : 50 + rand() * 0.1);
    const cmp = new Float64Array(3 * 300);
    for (let i = 0; i < cmp.length; i++) cmp[i] = (rand() - 0.3) * 200;
    expect(Array.from(c2c(ref, cmp).distance)).toEqual(Array.from(bruteC2C(ref, cmp)));
  });

  it('gives NaN and −1 against an empty reference', () => {
    const r = c2c(new Float64Array(0), new Float64Array([1, 2, 3]));
    expect(Number.isNaN(r.distance[0])).toBe(true);
    expect(r.nearest[0]).toBe(-1);
    expect(nearest(buildGrid(new Float64Array(0)), 0, 0, 0, new Float64Array(1))).toBe(-1);
  });
});

describe('normals', () => {
  it('PCA of a tilted plane gives its normal, oriented towards +Z; too few neighbours give NaN', () => {
    const rand = rng(7);
    const pts = new Float64Array(3 * 500);
    // Plane z = 0.5x − 0.25y: normal ∝ (−0.5, 0.25, 1).
    for (let i = 0; i < 500; i++) {
      const x = rand() * 10, y = rand() * 10;
      pts.set([x, y, 0.5 * x - 0.25 * y], 3 * i);
    }
    const n = normalsAt(pts, new Float64Array([5, 5, 1.25, 100, 100, 100]), { radius: 2 });
    const len = Math.hypot(-0.5, 0.25, 1);
    expect(n[0]).toBeCloseTo(-0.5 / len, 10);
    expect(n[1]).toBeCloseTo(0.25 / len, 10);
    expect(n[2]).toBeCloseTo(1 / len, 10);
    expect(Number.isNaN(n[3])).toBe(true);
    const down = normalsAt(pts, new Float64Array([5, 5, 1.25]), { radius: 2, orientation: [0, 0, -1] });
    expect(down[2]).toBeCloseTo(-1 / len, 10);
  });

  it('refuses a missing normal scale and a bad cylinder', () => {
    const p = new Float64Array([0, 0, 0]);
    expect(() => m3c2(p, p, p, { cylinderRadius: 1, halfLength: 1 })).toThrow(/normals or a positive normalRadius/);
    expect(() => m3c2(p, p, p, { cylinderRadius: 0, halfLength: 1, normalRadius: 1 })).toThrow(/positive/);
    expect(() => m3c2(p, p, p, { cylinderRadius: 1, halfLength: 1, normals: new Float64Array(6) })).toThrow(/2 vectors for 1 cores/);
  });
});

describe('ISPRS filter metrics', () => {
  it('computes a, b, c, d, Type I/II, total error and kappa of a hand-worked example', () => {
    // Reference: 4 ground, 6 object (classes 1 and 6 are both "object"). Prediction: one ground missed, one object taken for ground.
    const ref = Uint8Array.from([2, 2, 2, 2, 1, 1, 6, 6, 6, 1]);
    const pred = Uint8Array.from([2, 2, 2, 1, 2, 1, 6, 1, 6, 6]);
    expect(filterConfusion(ref, pred)).toEqual({ a: 3, b: 1, c: 1, d: 5 });
    const m = filterMetrics(ref, pred);
    expect(m.n).toBe(10);
    expect(m.typeI).toBeCloseTo(1 / 4, 15);
    expect(m.typeII).toBeCloseTo(1 / 6, 15);
    expect(m.total).toBeCloseTo(0.2, 15);
    // po = 0.8, pe = (4·4 + 6·6)/100 = 0.52, kappa = 0.28/0.48.
    expect(m.kappa).toBeCloseTo(0.28 / 0.48, 12);
    expect(() => filterMetrics(ref, pred.subarray(1))).toThrow(/10 points, prediction 9/);
  });
});

/** An epoch of a generated site (buildings, trees, a stockpile: walls and slopes tilt the normals) as local xyz. */
function sceneXyz(epoch: 1 | 2): Float64Array {
  const o = { points: 60_000, extent: 120, seed: 3, epoch } as const;
  const { scale: s, offset: f } = describeScene(o);
  const parts: number[] = [];
  for (const c of generateScene(o)) for (let i = 0; i < c.count; i++) parts.push(c.X[i] * s[0] + f[0] - 500_000, c.Y[i] * s[1] + f[1] - 5_000_000, c.Z[i] * s[2] + f[2]);
  return Float64Array.from(parts);
}

describe('change.wasm, the M3C2 tile kernel of filters.m3c2', () => {
  it('equals the TypeScript m3c2Tile bit for bit: mean and median, voxel cores and every point', async () => {
    const kernel = await loadChangeKernel();
    const e1 = sceneXyz(1), e2 = sceneXyz(2);
    const sub = voxelCores(e1, 3);
    const cores = new Float64Array(3 * sub.cores.length);
    sub.cores.forEach((p, k) => cores.set(e1.subarray(3 * p, 3 * p + 3), 3 * k));
    const cases: TileTask[] = [];
    for (const statistic of ['mean', 'median'] as const) {
      // A long cylinder (half-length 20): tilted axes cross many columns (the "tall" path of the query).
      const options = { cylinderRadius: 1.5, halfLength: 20, normalRadius: 3, statistic, minPointsForStats: 5 };
      cases.push({ epoch1: e1, epoch2: e2, cores, nCore: cores.length / 3, options });
      cases.push({ epoch1: e1, epoch2: e2, nCore: 20_000, options: { ...options, halfLength: 2 } });
    }
    let tilted = 0;
    for (const t of cases) {
      const ref = m3c2Tile(t), got = kernel.m3c2Tile(t);
      expect(got.distance.length).toBe(t.nCore);
      for (const k of ['distance', 'lod95', 'n1', 'n2'] as const) {
        expect(Buffer.from(got[k].buffer).equals(Buffer.from(ref[k].buffer)), `${t.options.statistic} ${k}`).toBe(true);
      }
      expect(ref.distance.filter(Number.isFinite).length).toBeGreaterThan(0.9 * t.nCore);
      tilted += m3c2(t.epoch1, t.epoch2, (t.cores ?? t.epoch1).subarray(0, 3 * t.nCore), { ...t.options, registrationError: 0 }).normals.filter((v, i) => i % 3 === 2 && v < 0.7).length;
    }
    expect(tilted, 'cores on walls and slopes').toBeGreaterThan(100);
    // Bad input is refused with a reason, not a trap.
    expect(() => kernel.m3c2Tile({ ...cases[0], epoch1: Float64Array.of(0, 0, NaN) })).toThrow(/non-finite coordinate/);
  });
});
