// Building / vegetation classification (issue 13, filters.objects): accuracy floors on generated scenes and
// on the labelled real tiles (above the oracle baseline), cars / free-standing walls / shrubs never
// buildings, US-feet data, identical classes for any package size and worker count, and the error for a
// missing attribute.
import { afterAll, describe, expect, it } from 'vitest';
import { Engine } from '@vantage/pipeline';
import { loadKernel } from '@vantage/wasm-kernels';
import { FEATURE_SCALES } from '@vantage/classify';
import {
  accuracy, benchRegistry, referenceHag, runObjects, sceneCloud, scatteringBaseline, thinned, tileCloud, type LabelledCloud,
} from './bench/accuracy-objects.ts';

const engine = new Engine({ registry: benchRegistry(), threads: 2 });
afterAll(() => engine.close());

describe('filters.objects on a generated scene (true ground and HAG)', () => {
  const cloud = sceneCloud(200_000, 3);
  it('reaches overall accuracy 0.97 and F1 0.95 for ground, building and high vegetation; no car becomes a building', async () => {
    const r = await runObjects(cloud, { ground: 'truth', hag: cloud.trueHag, engine });
    const a = accuracy(cloud.truth, r.classes);
    expect(a.exact).toBeGreaterThanOrEqual(0.97);
    expect(a.classF1[2]).toBeGreaterThanOrEqual(0.95);
    expect(a.classF1[6]).toBeGreaterThanOrEqual(0.95);
    expect(a.classF1[5]).toBeGreaterThanOrEqual(0.95);
    let cars = 0, carsAsBuilding = 0;
    for (let i = 0; i < cloud.n; i++) if (cloud.truth[i] === 1) { cars++; if (r.classes[i] === 6) carsAsBuilding++; }
    expect(cars).toBeGreaterThan(0);
    expect(carsAsBuilding).toBe(0);
    // Noise and water keep their classes.
    for (let i = 0; i < cloud.n; i++) if ([7, 9, 18].includes(cloud.truth[i])) expect(r.classes[i]).toBe(cloud.truth[i]);
  });

  it('through filters.ground and filters.hag (the whole chain) still reaches OA 0.97 and F1 0.95', async () => {
    const r = await runObjects(cloud, { ground: 'vantage', engine });
    const a = accuracy(cloud.truth, r.classes);
    expect(a.exact).toBeGreaterThanOrEqual(0.97);
    for (const c of [2, 5, 6]) expect(a.classF1[c]).toBeGreaterThanOrEqual(0.95);
    for (let i = 0; i < cloud.n; i++) if (cloud.truth[i] === 1) expect(r.classes[i]).not.toBe(6);
  });

  it('through the whole classify chain from unclassified points: noise above the ground is 18, below it 7', async () => {
    // pipelines/classify.json's chain (outliers → ground → hag → objects) on the scene with every class
    // reset to 1: the scene's low noise lies 0.5-15.5 m below the ground, its high noise 30-120 m above.
    const input: LabelledCloud = { ...cloud, truth: new Uint8Array(cloud.n).fill(1) };
    const r = await runObjects(input, { ground: 'vantage', outliers: true, engine });
    const count = (t: number, p: number) => { let k = 0; for (let i = 0; i < cloud.n; i++) if (cloud.truth[i] === t && r.classes[i] === p) k++; return k; };
    const total = (t: number) => cloud.truth.reduce((a, c) => a + (c === t ? 1 : 0), 0);
    const predicted = (p: number) => r.classes.reduce((a, c) => a + (c === p ? 1 : 0), 0);
    expect(total(18)).toBeGreaterThan(10);
    expect(total(7)).toBeGreaterThan(10);
    expect(count(18, 18) / total(18)).toBeGreaterThanOrEqual(0.95);
    expect(count(7, 7) / total(7)).toBeGreaterThanOrEqual(0.8);
    expect(count(7, 18)).toBe(0);
    expect(count(18, 7)).toBe(0);
    // What else comes out 18 are points filters.outliers took for noise (roof / façade corners it isolates):
    // fewer than the scene's noise returns (NOISE_FRACTION, 0.05 % of the pulses).
    expect(predicted(18) - count(18, 18)).toBeLessThan(0.0005 * cloud.n);
  });

  it('gives the same classes for any package size and worker count', async () => {
    const small = sceneCloud(60_000, 5);
    const runs = [];
    for (const [maxPackagePoints, workers] of [[4096, 1], [25_000, 2], [60_000, 2]]) {
      // The whole chain (ground → hag → objects): each node's result is independent of the tiling.
      runs.push((await runObjects(small, { ground: 'vantage', maxPackagePoints, workers })).classes);
    }
    expect(runs[0].some((c) => c === 6)).toBe(true);
    expect(Buffer.from(runs[1]).equals(Buffer.from(runs[0]))).toBe(true);
    expect(Buffer.from(runs[2]).equals(Buffer.from(runs[0]))).toBe(true);
  });

  it('classifies the same scene in US survey feet like the metric one', async () => {
    const small = sceneCloud(60_000, 5);
    const ft = 1200 / 3937;
    const feet: LabelledCloud = {
      ...small, name: 'feet', xyz: small.xyz.map((v) => v / ft), trueHag: small.trueHag!.map((v) => v / ft), offset: [small.offset[0] / ft, small.offset[1] / ft, 0],
      crs: { source: 'wkt', wkt: 'PROJCS["test (ftUS)",GEOGCS["NAD83",DATUM["North_American_Datum_1983",SPHEROID["GRS 1980",6378137,298.257222101]],PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],UNIT["US survey foot",0.304800609601219]]' },
    };
    const m = await runObjects(small, { ground: 'truth', hag: small.trueHag, engine });
    const f = await runObjects(feet, { ground: 'truth', hag: feet.trueHag, engine });
    let same = 0;
    for (let i = 0; i < small.n; i++) if (m.classes[i] === f.classes[i]) same++;
    expect(same / small.n).toBeGreaterThan(0.999);
  });
});

/** A crafted site on flat ground (z = 0): a house, a free-standing wall, a car, a shrub, a tree. */
function craftedSite(): { cloud: LabelledCloud; part: Uint8Array } {
  const xyz: number[] = [], truth: number[] = [], part: number[] = [], rn: number[] = [], nr: number[] = [];
  let seed = 7;
  const rand = () => ((seed = (seed * 1103515245 + 12345) >>> 0) / 2 ** 32);
  const add = (x: number, y: number, z: number, c: number, p: number, r = 1, n = 1) => { xyz.push(x, y, z); truth.push(c); part.push(p); rn.push(r); nr.push(n); };
  const noise = () => (rand() - 0.5) * 0.03;
  for (let x = 0; x < 60; x += 0.35) {
    for (let y = 0; y < 40; y += 0.35) {
      const jx = x + rand() * 0.2, jy = y + rand() * 0.2;
      if (jx > 5 && jx < 15 && jy > 5 && jy < 17) add(jx, jy, 6 + 0.6 * Math.min(jy - 5, 17 - jy) + noise(), 6, 1); // gable roof
      else if (jx > 40 && jx < 44.5 && jy > 30 && jy < 31.8) add(jx, jy, 1.45 + noise() / 3, 1, 3); // car top
      else {
        const d = Math.hypot(jx - 30, jy - 30);
        if (d < 4) { // tree: porous crown, two returns
          add(jx, jy, 8 + 2 * Math.sqrt(1 - (d / 4) ** 2) - rand() * 0.6, 5, 5, 1, 2);
          add(jx, jy, 4 + rand() * 3, 5, 5, 2, 2);
        } else if (Math.hypot(jx - 50, jy - 10) < 1.5) {
          add(jx, jy, 1.2 * Math.sqrt(1 - (Math.hypot(jx - 50, jy - 10) / 1.5) ** 2) - rand() * 0.1 + 0.1, 3, 4); // shrub
        } else add(jx, jy, noise(), 2, 0);
      }
    }
  }
  // A free-standing garden wall, 2.2 m high, 20 m long, and the house's façades (vertical strips).
  for (let y = 20; y < 40; y += 0.3) for (let z = 0.1; z < 2.2; z += 0.3) add(25 + rand() * 0.05, y + rand() * 0.1, z, 1, 2);
  for (let x = 5; x < 15; x += 0.4) for (let z = 0.2; z < 6; z += 0.5) { add(x, 5 + rand() * 0.02, z, 6, 1); add(x, 17 - rand() * 0.02, z, 6, 1); }
  const n = truth.length;
  return {
    cloud: {
      name: 'crafted', n, xyz: Float64Array.from(xyz), truth: Uint8Array.from(truth), returnNumber: Uint8Array.from(rn), numberOfReturns: Uint8Array.from(nr),
      crs: { source: 'none' }, scale: [0.001, 0.001, 0.001], offset: [0, 0, 0], trueHag: Float32Array.from({ length: n }, (_, i) => xyz[3 * i + 2]),
    },
    part: Uint8Array.from(part),
  };
}

describe('filters.objects on a crafted site', () => {
  it('makes the roof and façades building, never the free-standing wall, the car, the shrub or the tree', async () => {
    const { cloud, part } = craftedSite();
    const r = await runObjects(cloud, { ground: 'truth', hag: cloud.trueHag, engine });
    const share = (p: number, c: number) => {
      let k = 0, t = 0;
      for (let i = 0; i < cloud.n; i++) if (part[i] === p) { t++; if (r.classes[i] === c) k++; }
      return k / t;
    };
    expect(share(1, 6)).toBeGreaterThan(0.95); // house
    expect(share(2, 6)).toBe(0); // wall
    expect(share(3, 6)).toBe(0); // car
    expect(share(3, 1)).toBeGreaterThan(0.9); // the car is "other"
    expect(share(4, 6)).toBe(0); // shrub
    expect(share(5, 6)).toBe(0); // tree
    expect(share(5, 5) + share(5, 4)).toBeGreaterThan(0.95);
  });
});

describe('filters.objects on labelled real tiles, above the tuned scattering baseline', () => {
  // Floors: the oracle baseline (threshold tuned on the tile itself, HAG from the reference ground), and
  // building-vs-vegetation accuracy 0.95 with the reference ground (0.9 through filters.ground, whose
  // misses on large flat roofs and low vegetation count against it).
  for (const [rel, chainFloor] of [['lastools/house.laz', 0.95], ['lastools/fusa.laz', 0.93], ['pdal/las_with_several_extra_byte_bloc.laz', 0.9]] as const) {
    it(`${rel}: building vs vegetation, reference ground and whole chain`, async () => {
      const cloud = await tileCloud(rel);
      const base = await scatteringBaseline(cloud, referenceHag(cloud));
      const ref = accuracy(cloud.truth, (await runObjects(cloud, { ground: 'truth', engine })).classes);
      expect(ref.buildingVsVegetation).toBeGreaterThan(base.accuracy);
      expect(ref.buildingVsVegetation).toBeGreaterThanOrEqual(0.95);
      expect(ref.f1.building).toBeGreaterThanOrEqual(0.85);
      const chain = accuracy(cloud.truth, (await runObjects(cloud, { ground: 'vantage', engine })).classes);
      expect(chain.buildingVsVegetation).toBeGreaterThan(base.accuracy);
      expect(chain.buildingVsVegetation).toBeGreaterThanOrEqual(chainFloor);
    });
  }
  it('a sparser survey (every 4th point of fusa.laz, ~1 point/m²) still separates buildings from vegetation', async () => {
    const cloud = thinned(await tileCloud('lastools/fusa.laz'), 4);
    const hag = referenceHag(cloud);
    const base = await scatteringBaseline(cloud, hag);
    const a = accuracy(cloud.truth, (await runObjects(cloud, { ground: 'truth', engine })).classes);
    expect(a.buildingVsVegetation).toBeGreaterThan(base.accuracy);
    expect(a.buildingVsVegetation).toBeGreaterThanOrEqual(0.95);
  });
  it('lastools/lake.laz (no buildings): vegetation stays vegetation, water stays water', async () => {
    const cloud = await tileCloud('lastools/lake.laz');
    for (const ground of ['truth', 'vantage'] as const) {
      const r = await runObjects(cloud, { ground, engine });
      const a = accuracy(cloud.truth, r.classes);
      let buildings = 0;
      for (let i = 0; i < cloud.n; i++) {
        if (r.classes[i] === 6) buildings++;
        if (cloud.truth[i] === 9) expect(r.classes[i]).toBe(9);
      }
      expect(buildings / cloud.n).toBeLessThan(0.005);
      expect(a.buildingVsVegetation).toBeGreaterThanOrEqual(0.95);
    }
  });
});

describe('eigenScales kernel', () => {
  it('gives, from one search, the PCA of normals at each k (same k-th distances, eigenvalues to float precision)', async () => {
    const knn = await loadKernel('knn');
    const cloud = sceneCloud(20_000, 2);
    const xyz = Float32Array.from(cloud.xyz, (v, i) => v - cloud.xyz[i % 3]);
    const S = FEATURE_SCALES.length;
    const r = knn.eigenScales(xyz, 5000, [...FEATURE_SCALES]);
    FEATURE_SCALES.forEach((k, s) => {
      const q = knn.normals(xyz, 5000, k);
      for (let i = 0; i < 5000; i++) {
        expect(r.kthAll[i * S + s]).toBe(q.kth[i]);
        const scale = Math.abs(q.eigenvalues[3 * i + 2]) + 1e-9;
        for (let a = 0; a < 3; a++) expect(Math.abs(r.eigenvalues[3 * (i * S + s) + a] - q.eigenvalues[3 * i + a]) / scale).toBeLessThan(1e-3);
        // The same plane: normals parallel.
        const dot = Math.abs(r.normals[3 * (i * S + s)] * q.normals[3 * i] + r.normals[3 * (i * S + s) + 1] * q.normals[3 * i + 1] + r.normals[3 * (i * S + s) + 2] * q.normals[3 * i + 2]);
        if (q.eigenvalues[3 * i + 1] > 2 * q.eigenvalues[3 * i] + 1e-6) expect(dot).toBeGreaterThan(0.99);
      }
      if (s === S - 1) for (let i = 0; i < 5000; i++) expect(r.kth[i]).toBe(q.kth[i]);
    });
  });
});

describe('filters.objects input checks', () => {
  it('names the node and the missing HeightAboveGround', async () => {
    const cloud = sceneCloud(5_000, 1);
    await expect(runObjects(cloud, { ground: 'truth', omitHag: true, engine })).rejects.toThrow(/node objects \(filters\.objects\) needs attribute HeightAboveGround on input "in"/);
  });
});
