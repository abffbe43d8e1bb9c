import { beforeAll, describe, expect, it } from 'vitest';
import { CLASS, describeScene, pointInPolygon, sceneTruth, type BuildingTruth, type SceneTruth } from '../src/index.ts';
import { collect, distToPolygon, type Cloud } from './helpers.ts';

const OPTS = { points: 1_000_000, seed: 1 };
let c: Cloud;
let truth: SceneTruth;
let buildings: BuildingTruth[];

beforeAll(() => {
  c = collect(OPTS);
  truth = sceneTruth(OPTS);
  buildings = truth.buildings();
});

function classCounts(cl: Cloud): Record<number, number> {
  const out: Record<number, number> = {};
  for (let i = 0; i < cl.count; i++) out[cl.cls[i]] = (out[cl.cls[i]] ?? 0) + 1;
  return out;
}

describe('scene: a 1 M point demo scene', () => {
  it('has every class (ground, veg 3/4/5, building, noise 7/18, water, road, cars)', () => {
    const k = classCounts(c);
    console.log('class counts (1 M, seed 1):', JSON.stringify(k));
    for (const cls of [1, 2, 3, 4, 5, 6, 7, 9, 11, 18]) expect(k[cls] ?? 0, `class ${cls}`).toBeGreaterThan(0);
    const noise = (k[7] ?? 0) + (k[18] ?? 0);
    expect(noise / c.count).toBeGreaterThan(0.0002);
    expect(noise / c.count).toBeLessThan(0.001);
    expect(k[2] / c.count).toBeGreaterThan(0.4); // mostly ground, like real ALS
    expect(k[6] / c.count).toBeGreaterThan(0.03);
    expect(k[5] / c.count).toBeGreaterThan(0.03);
  });

  it('points lie inside the described bounds', () => {
    const b = describeScene(OPTS).bounds;
    for (let i = 0; i < c.count; i++) {
      if (c.x[i] < b.min[0] || c.x[i] > b.max[0] || c.y[i] < b.min[1] || c.y[i] > b.max[1] || c.z[i] < b.min[2] || c.z[i] > b.max[2]) {
        throw new Error(`point ${i} (${c.x[i]}, ${c.y[i]}, ${c.z[i]}) outside ${JSON.stringify(b)}`);
      }
    }
  });

  it('terrain has real relief and slopes', () => {
    let zmin = Infinity, zmax = -Infinity;
    for (let i = 0; i < c.count; i++) if (c.cls[i] === CLASS.ground) { zmin = Math.min(zmin, c.z[i]); zmax = Math.max(zmax, c.z[i]); }
    expect(zmax - zmin).toBeGreaterThan(4);
    expect(zmax - zmin).toBeLessThan(120);
  });

  it('returns are consistent and multi-return pulses are mostly vegetation', () => {
    let multi = 0, multiVeg = 0, lastGroundUnderVeg = 0;
    for (let i = 0; i < c.count; i++) {
      const rn = c.rn[i], nr = c.nr[i];
      if (!(rn >= 1 && rn <= nr && nr <= 5)) throw new Error(`point ${i}: return ${rn} of ${nr}`);
      if (nr > 1 && rn === 1) { multi++; if (c.cls[i] >= 3 && c.cls[i] <= 5) multiVeg++; }
      if (nr > 1 && rn === nr && c.cls[i] === CLASS.ground) lastGroundUnderVeg++;
    }
    expect(multi).toBeGreaterThan(10_000);
    expect(multiVeg / multi).toBeGreaterThan(0.95);
    expect(lastGroundUnderVeg).toBeGreaterThan(1000);
    // returns of one pulse are consecutive, share the gps time, and descend
    for (let i = 0; i < c.count; i++) {
      if (c.rn[i] > 1) {
        if (c.rn[i - 1] !== c.rn[i] - 1 || c.gps[i - 1] !== c.gps[i]) throw new Error(`returns of pulse at ${i} not consecutive`);
        if (c.z[i] > c.z[i - 1]) throw new Error(`return ${c.rn[i]} above return ${c.rn[i - 1]} at ${i}`);
      }
    }
  });

  it('building points lie inside building footprints and above the ground', () => {
    let n = 0, boundary = 0;
    for (let i = 0; i < c.count; i++) {
      if (c.cls[i] !== CLASS.building) continue;
      n++;
      const x = c.x[i], y = c.y[i];
      let B = truth.buildingAt(x, y);
      if (!B) {
        // wall points sit on the footprint edge (mm rounding may put them just outside)
        B = buildings.find((b) => distToPolygon(x, y, b.polygon) < 0.005) ?? null;
        if (B) boundary++;
      }
      if (!B) throw new Error(`building point ${i} (${x}, ${y}) outside every footprint`);
      const g = truth.groundZ(x, y);
      if (!(c.z[i] > g + 0.05)) throw new Error(`building point ${i} not above ground (${c.z[i]} vs ${g})`);
      if (!(c.z[i] <= B.ridgeZ + 0.1)) throw new Error(`building point ${i} above its roof`);
    }
    expect(n).toBeGreaterThan(1000);
    expect(boundary / n).toBeLessThan(0.25); // only wall points can sit on the edge
    expect(buildings.some((b) => b.roof === 'flat')).toBe(true);
    expect(buildings.some((b) => b.roof === 'gable')).toBe(true);
    expect(buildings.some((b) => b.roof === 'hip')).toBe(true);
    expect(buildings.some((b) => b.polygon.length === 6)).toBe(true); // L-shaped
    const h = buildings.map((b) => b.ridgeZ - b.baseZ);
    expect(Math.min(...h)).toBeGreaterThanOrEqual(4);
    expect(Math.max(...h)).toBeLessThanOrEqual(30.5);
  });

  it('walls: a few points (grazing angle), not many', () => {
    // wall points: building points well below the eaves of their building
    let walls = 0, bld = 0;
    for (let i = 0; i < c.count; i++) {
      if (c.cls[i] !== CLASS.building) continue;
      bld++;
      const B = truth.buildingAt(c.x[i], c.y[i]) ?? buildings.find((b) => distToPolygon(c.x[i], c.y[i], b.polygon) < 0.005)!;
      if (c.z[i] < B.eaveZ - 0.5) walls++;
    }
    expect(walls).toBeGreaterThan(0);
    expect(walls / bld).toBeLessThan(0.25);
  });

  it('no ground points under building footprints (occlusion)', () => {
    let ground = 0;
    for (let i = 0; i < c.count; i++) {
      if (c.cls[i] !== CLASS.ground && c.cls[i] !== CLASS.road) continue;
      ground++;
      const B = truth.buildingAt(c.x[i], c.y[i]);
      if (B) throw new Error(`ground point ${i} (${c.x[i]}, ${c.y[i]}) inside building ${B.id}`);
    }
    expect(ground).toBeGreaterThan(100_000);
  });

  it('ground points follow the true terrain; water is flat, sparse and dark', () => {
    let maxErr = 0;
    for (let i = 0; i < c.count; i += 7) {
      if (c.cls[i] !== CLASS.ground) continue;
      maxErr = Math.max(maxErr, Math.abs(c.z[i] - truth.groundZ(c.x[i], c.y[i])));
    }
    expect(maxErr).toBeLessThan(0.08);
    let wz = Infinity, wZ = -Infinity, wi = 0, nw = 0, gi = 0, ng = 0;
    for (let i = 0; i < c.count; i++) {
      if (c.cls[i] === CLASS.water) {
        nw++; wi += c.intensity[i]; wz = Math.min(wz, c.z[i]); wZ = Math.max(wZ, c.z[i]);
        if (!truth.isWater(c.x[i], c.y[i])) throw new Error(`water point ${i} outside the lake`);
      }
      else if (c.cls[i] === CLASS.ground) { ng++; gi += c.intensity[i]; }
    }
    expect(wZ - wz).toBeLessThan(0.25);
    expect(Math.abs((wz + wZ) / 2 - truth.waterLevel!)).toBeLessThan(0.05);
    expect(wi / nw).toBeLessThan(0.2 * (gi / ng));
    // sparse: water has fewer points per m² than land (absorption)
    const landDensity = c.count / (describeScene(OPTS).extent ** 2);
    let waterArea = 0;
    const E = describeScene(OPTS).extent;
    for (let gx = 0.5; gx < E; gx += 1) for (let gy = 0.5; gy < E; gy += 1) if (truth.isWater(500000 + gx, 5400000 + gy)) waterArea++;
    expect(nw / waterArea).toBeLessThan(0.6 * landDensity);
  });

  it('road surface is lower intensity; cars are small objects on the road', () => {
    let ri = 0, nr = 0, gi = 0, ng = 0, cars = 0;
    for (let i = 0; i < c.count; i++) {
      if (c.cls[i] === CLASS.road) { ri += c.intensity[i]; nr++; }
      else if (c.cls[i] === CLASS.ground) { gi += c.intensity[i]; ng++; }
      else if (c.cls[i] === CLASS.unclassified) {
        cars++;
        const hag = c.z[i] - truth.groundZ(c.x[i], c.y[i]);
        if (!(truth.roadDistance(c.x[i], c.y[i]) < 4 && hag > 0.7 && hag < 1.7)) throw new Error(`car point ${i}: hag ${hag}`);
      }
    }
    expect(ri / nr).toBeLessThan(0.6 * (gi / ng));
    expect(cars).toBeGreaterThan(20);
  });

  it('vegetation classes follow height above ground (3 < 2 m <= 4 < 5 m <= 5)', () => {
    for (let i = 0; i < c.count; i += 3) {
      const k = c.cls[i];
      if (k < 3 || k > 5) continue;
      const hag = c.z[i] - truth.groundZ(c.x[i], c.y[i]);
      const want = hag < 2 ? 3 : hag < 5 ? 4 : 5;
      if (Math.abs(hag - 2) > 0.01 && Math.abs(hag - 5) > 0.01 && k !== want) throw new Error(`veg point ${i}: class ${k} at ${hag} m`);
    }
  });

  it('flight strips: gpsTime non-decreasing within each strip, strips in time order, scanner attributes', () => {
    const info = describeScene(OPTS);
    const last = new Map<number, number>();
    const stripFirst = new Map<number, number>();
    let eof = 0, sdf0 = 0, sdf1 = 0, ovl = 0, maxAngle = 0;
    for (let i = 0; i < c.count; i++) {
      const s = c.psid[i];
      if (!(s >= 1 && s <= info.flightStrips)) throw new Error(`bad pointSourceId ${s}`);
      const prev = last.get(s);
      if (prev !== undefined && c.gps[i] < prev) throw new Error(`gps decreases in strip ${s} at ${i}`);
      last.set(s, c.gps[i]);
      if (!stripFirst.has(s)) stripFirst.set(s, c.gps[i]);
      eof += c.eof[i]; ovl += c.overlap[i];
      if (c.sdf[i]) sdf1++; else sdf0++;
      maxAngle = Math.max(maxAngle, Math.abs(c.angle[i]));
    }
    expect(last.size).toBe(info.flightStrips);
    expect(info.flightStrips).toBeGreaterThanOrEqual(3);
    const starts = [...stripFirst.entries()].sort((a, b) => a[0] - b[0]).map((e) => e[1]);
    for (let i = 1; i < starts.length; i++) expect(starts[i]).toBeGreaterThan(starts[i - 1]);
    expect(eof).toBeGreaterThan(0);
    expect(sdf0).toBeGreaterThan(0.3 * c.count);
    expect(sdf1).toBeGreaterThan(0.3 * c.count);
    expect(ovl / c.count).toBeGreaterThan(0.05); // strips overlap
    expect(ovl / c.count).toBeLessThan(0.5);
    expect(maxAngle * 0.006).toBeGreaterThan(10);
    expect(maxAngle * 0.006).toBeLessThan(20);
  });

  it('sampling is even like a scanner (nearest neighbours far more regular than uniform random)', () => {
    // first returns of one flight strip: the fraction of points whose nearest neighbour is
    // closer than 0.3 x the mean spacing (uniform random / Poisson: 1 - exp(-pi 0.09) ~ 25%)
    const pts: number[] = [];
    for (let i = 0; i < c.count; i++) if (c.rn[i] === 1 && c.psid[i] === 2 && c.cls[i] !== CLASS.water) pts.push(c.x[i] - 500000, c.y[i] - 5400000);
    const n = pts.length / 2;
    let xmin = Infinity, xmax = -Infinity;
    for (let i = 0; i < n; i++) { xmin = Math.min(xmin, pts[2 * i]); xmax = Math.max(xmax, pts[2 * i]); }
    const E = describeScene(OPTS).extent;
    const density = n / ((xmax - xmin) * E);
    const spacing = 1 / Math.sqrt(density);
    const cell = 1;
    const grid = new Map<number, number[]>();
    for (let i = 0; i < n; i++) {
      const k = Math.floor(pts[2 * i] / cell) * 100000 + Math.floor(pts[2 * i + 1] / cell);
      let a = grid.get(k); if (!a) grid.set(k, (a = [])); a.push(i);
    }
    let close = 0, tested = 0;
    for (let i = 0; i < n; i += 5) {
      const x = pts[2 * i], y = pts[2 * i + 1];
      if (x < xmin + 2 || x > xmax - 2 || y < 2 || y > E - 2) continue;
      const gx = Math.floor(x / cell), gy = Math.floor(y / cell);
      let best = Infinity;
      for (let dx = -1; dx <= 1; dx++) for (let dy = -1; dy <= 1; dy++) {
        for (const j of grid.get((gx + dx) * 100000 + gy + dy) ?? []) {
          if (j === i) continue;
          const d = Math.hypot(pts[2 * j] - x, pts[2 * j + 1] - y);
          if (d < best) best = d;
        }
      }
      tested++;
      if (best < 0.3 * spacing) close++;
    }
    expect(tested).toBeGreaterThan(10_000);
    expect(close / tested).toBeLessThan(0.06);
  });
});
