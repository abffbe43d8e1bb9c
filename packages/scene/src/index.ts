/**
 * @vantage/scene — deterministic synthetic airborne LiDAR scenes (demo data + ground truth).
 *
 * The world (terrain, lake, roads, buildings, trees, shrubs, cars) is a pure function of the
 * seed, the extent and coordinates; an airborne scanner is simulated over it (parallel flight
 * strips, scan lines, pulses on a jittered grid, 1–4 returns per pulse). Output is streamed
 * as struct-of-arrays PointChunks in acquisition order, so memory stays bounded at any size.
 */
import type { PointChunk } from '@vantage/las';
import { Simulator, makePlan, scenePartition, streamChunks, CLASS, NOISE_FRACTION, type Plan } from './generate.ts';
import {
  CELL, MAX_OBJECT_HEIGHT, SceneModel, buildingPolygon, defaultExtent, insideBuilding, stockpilePolygons,
  type Building,
} from './model.ts';

export { CLASS, NOISE_FRACTION };
export { STOCKPILE_HEIGHT } from './model.ts';

/** Classes a bare-earth (DTM) filter should treat as ground. */
export const GROUND_CLASSES: readonly number[] = [CLASS.ground, CLASS.road];

export interface SceneOptions {
  /** Exact number of points to generate. */
  points: number;
  /** Default 1. */
  seed?: number;
  /** 1 (default) or 2: the same site with known changes (see sceneChanges). */
  epoch?: 1 | 2;
  /** Side of the square scene in metres; default sqrt(points / 9) (~9 pts/m²). */
  extent?: number;
  /** Real coordinates of the south-west corner; default [500000, 5400000] (UTM 32N). */
  origin?: [number, number];
}

export interface SceneInfo {
  scale: [number, number, number];
  offset: [number, number, number];
  pointFormat: 7;
  crs: { epsg: 32632; wkt: string };
  /** Approximate, from the scene model (terrain range, object and noise heights). */
  bounds: { min: [number, number, number]; max: [number, number, number] };
  expectedPoints: number;
  /** Scene side length (m) and south-west corner (real coordinates). */
  extent: number;
  origin: [number, number];
  epoch: 1 | 2;
  seed: number;
  /** Number of flight strips (pointSourceId = 1..flightStrips). */
  flightStrips: number;
}

export type ChangeKind = 'building-new' | 'building-demolished' | 'trees-felled' | 'stockpile';

export interface ChangeRegion {
  id: string;
  kind: ChangeKind;
  /** Changed area, real coordinates, counter-clockwise (building footprint, crown hull box, pile base). */
  polygon: [number, number][];
  /**
   * Axis-aligned box (real coordinates) that contains every point that can differ between the
   * epochs, including ground-occlusion (shadow) effects of slanted pulses near buildings.
   */
  bbox: { min: [number, number]; max: [number, number] };
  /** Sub-polygon where the change is uniform (stockpile: the flat top, dz == expectedDz). */
  core?: [number, number][];
  /** Stockpile: height rise of the ground (m) over `core`. */
  expectedDz?: number;
}

export interface BuildingTruth {
  id: number;
  /** Footprint, real coordinates, counter-clockwise. */
  polygon: [number, number][];
  roof: 'flat' | 'gable' | 'hip';
  /** Absolute elevations: floor, eaves, top of roof. */
  baseZ: number; eaveZ: number; ridgeZ: number;
}

/** Ground-truth queries on the scene model, in real coordinates. */
export interface SceneTruth {
  info: SceneInfo;
  /** Bare-earth elevation (incl. the epoch-2 stockpile). */
  groundZ(x: number, y: number): number;
  isWater(x: number, y: number): boolean;
  /** Water surface elevation of the lake (null if the scene has none). */
  waterLevel: number | null;
  /** Distance to the nearest road centreline (asphalt half width 3.5 m). */
  roadDistance(x: number, y: number): number;
  /** Every building of this epoch inside the scene. */
  buildings(): BuildingTruth[];
  /** The building whose footprint contains (x, y), if any. */
  buildingAt(x: number, y: number): BuildingTruth | null;
}

export const CRS_WKT_32632 =
  'PROJCS["WGS 84 / UTM zone 32N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,' +
  'AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],' +
  'UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4326"]],' +
  'PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",9],' +
  'PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",0],' +
  'UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","32632"]]';

interface Resolved { points: number; seed: number; epoch: 1 | 2; extent: number; origin: [number, number] }

function resolve(opts: SceneOptions): Resolved {
  const points = opts.points;
  if (!Number.isInteger(points) || points < 0) throw new RangeError(`points must be a non-negative integer, got ${points}`);
  const seed = opts.seed ?? 1;
  if (!Number.isFinite(seed)) throw new RangeError(`seed must be a finite number, got ${seed}`);
  const epoch = opts.epoch ?? 1;
  if (epoch !== 1 && epoch !== 2) throw new RangeError(`epoch must be 1 or 2, got ${epoch}`);
  const extent = opts.extent ?? defaultExtent(points);
  if (!(extent > 0) || !Number.isFinite(extent)) throw new RangeError(`extent must be a positive number, got ${extent}`);
  const origin = opts.origin ?? [500000, 5400000];
  if (origin.length !== 2 || !origin.every(Number.isFinite)) throw new RangeError('origin must be [x, y]');
  return { points, seed, epoch, extent, origin: [origin[0], origin[1]] };
}

const modelCache = new Map<string, SceneModel>();
function modelFor(r: Resolved): SceneModel {
  const key = `${r.seed}|${r.extent}|${r.epoch}`;
  let m = modelCache.get(key);
  if (!m) {
    if (modelCache.size > 16) modelCache.clear();
    m = new SceneModel(r.seed, r.extent, r.epoch);
    modelCache.set(key, m);
  }
  return m;
}

function infoFor(r: Resolved, m: SceneModel): SceneInfo {
  const E = r.extent;
  let zmin = Infinity, zmax = -Infinity;
  const n = 48;
  for (let i = 0; i <= n; i++) {
    for (let j = 0; j <= n; j++) {
      const z = m.terrainZ((i / n) * E, (j / n) * E);
      if (z < zmin) zmin = z;
      if (z > zmax) zmax = z;
    }
  }
  if (m.lake) zmin = Math.min(zmin, m.lake.level);
  const [ox, oy] = r.origin;
  return {
    scale: [0.001, 0.001, 0.001],
    offset: [ox, oy, 0],
    pointFormat: 7,
    crs: { epsg: 32632, wkt: CRS_WKT_32632 },
    bounds: {
      min: [ox, oy, Math.floor(zmin - 16)],
      max: [ox + E, oy + E, Math.ceil(zmax + 121)],
    },
    expectedPoints: r.points,
    extent: E,
    origin: [ox, oy],
    epoch: r.epoch,
    seed: r.seed,
    flightStrips: m.strips.length,
  };
}

/** Header-level description of a scene (cheap; no points are generated). */
export function describeScene(opts: SceneOptions): SceneInfo {
  const r = resolve(opts);
  return infoFor(r, modelFor(r));
}

/**
 * Stream the scene as PointChunks of `chunkSize` points (last one smaller). Deterministic:
 * the same options give identical points regardless of chunkSize. Total = opts.points exactly.
 * X/Y/Z are integers in millimetres relative to `describeScene(opts).offset`.
 */
export function* generateScene(opts: SceneOptions, chunkSize: number = 1 << 20): Generator<PointChunk> {
  const r = resolve(opts);
  if (!Number.isInteger(chunkSize) || chunkSize < 1) throw new RangeError(`chunkSize must be a positive integer, got ${chunkSize}`);
  if (r.points === 0) return;
  // a private model instance: its cell cache is mutated while streaming
  const model = new SceneModel(r.seed, r.extent, r.epoch);
  const { plan, sim } = makePlan(model, r.points);
  yield* streamChunks(plan, sim, chunkSize);
}

/**
 * Points per part of a scene generated in parts (sceneParts / generateScenePart): about 1.5 s of
 * generation on one core here, small enough that two threads end within a part of each other and large
 * enough that the parts' fixed costs (the plan, the spill files each part writes) stay small.
 */
export const SCENE_PART_POINTS = 1 << 22;

/** One part of a scene generated in parts: its number, its first point's index in the whole and its count. */
export interface ScenePart {
  index: number;
  first: number;
  points: number;
}

/** The plan of the scene last generated in parts in this thread (made once per thread and scene, not per part). */
let partPlan: { key: string; plan: Plan; runs: ReturnType<typeof scenePartition> } | undefined;

function planInParts(opts: SceneOptions, partPoints: number): NonNullable<typeof partPlan> {
  const r = resolve(opts);
  if (!Number.isInteger(partPoints) || partPoints < 1) throw new RangeError(`partPoints must be a positive integer, got ${partPoints}`);
  const key = `${r.points}|${r.seed}|${r.epoch}|${r.extent}|${r.origin}|${partPoints}`;
  if (partPlan?.key !== key) {
    const { plan } = makePlan(new SceneModel(r.seed, r.extent, r.epoch), r.points);
    partPlan = { key, plan, runs: r.points ? scenePartition(plan, Math.ceil(r.points / partPoints)) : [] };
  }
  return partPlan;
}

/**
 * The scene cut into parts of about `partPoints` points that can be generated independently, in any
 * order, on any thread or host (generateScenePart): each part is a run of the scanner's blocks with its
 * own exact share of the points. The parts depend on the options and `partPoints` only. A scene of at most
 * `partPoints` points is one part, the same points as generateScene; a larger one is the same world and
 * scanner, its sampling adjusted to the count per part instead of over the whole acquisition.
 */
export function sceneParts(opts: SceneOptions, partPoints: number = SCENE_PART_POINTS): ScenePart[] {
  let first = 0;
  return planInParts(opts, partPoints).runs.map((run, index) => {
    const p = { index, first, points: run.points };
    first += run.points;
    return p;
  });
}

/**
 * One part of a scene generated in parts (see sceneParts), as PointChunks of `chunkSize` points in
 * acquisition order. The parts one after the other are the whole scene, exactly `opts.points` points.
 * `reuse`: one chunk object refilled each time (see streamChunks).
 */
export function* generateScenePart(opts: SceneOptions, index: number, partPoints: number = SCENE_PART_POINTS, chunkSize: number = 1 << 20, reuse = false): Generator<PointChunk> {
  if (!Number.isInteger(chunkSize) || chunkSize < 1) throw new RangeError(`chunkSize must be a positive integer, got ${chunkSize}`);
  const { plan, runs } = planInParts(opts, partPoints);
  const run = runs[index];
  if (!run) throw new RangeError(`part must be 0…${runs.length - 1}, got ${index}`);
  // The plan is shared by the parts of this thread (its model's caches only remember pure results);
  // each part gets a simulator of its own.
  yield* streamChunks(plan, new Simulator(plan.model, 1024, 256), chunkSize, run, reuse);
}

function toReal(poly: [number, number][], ox: number, oy: number): [number, number][] {
  return poly.map(([x, y]) => [x + ox, y + oy]);
}

function bboxOf(poly: [number, number][], margin: number): { min: [number, number]; max: [number, number] } {
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (const [x, y] of poly) { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); }
  return { min: [x0 - margin, y0 - margin], max: [x1 + margin, y1 + margin] };
}

/** Worst-case horizontal reach of a slanted pulse per metre of height (tan 17° + margin). */
const SLANT = 0.31;

/**
 * Ground truth of the epoch-2 changes (real coordinates). The regions are the same whichever
 * epoch `opts` names. Outside `bbox` of every region the two epochs sample the same world.
 * Scenes smaller than ~2 cells (≈ 100 m, ≈ 100 k points) have room for fewer or no changes.
 */
export function sceneChanges(opts: SceneOptions): ChangeRegion[] {
  const r = resolve({ ...opts, epoch: 2 });
  const m = modelFor(r);
  const [ox, oy] = r.origin;
  const out: ChangeRegion[] = [];
  for (const site of m.sites) {
    const obj = m.siteObjects(site);
    const id = `${site.kind}-${site.cx}-${site.cy}`;
    if (site.kind === 'building-new' || site.kind === 'building-demolished') {
      const B = obj.buildings[0];
      if (!B) continue;
      const poly = toReal(buildingPolygon(B), ox, oy);
      out.push({ id, kind: site.kind, polygon: poly, bbox: bboxOf(poly, (B.ridge + 4) * SLANT + 1) });
    } else if (site.kind === 'trees-felled') {
      if (!obj.trees.length) continue;
      let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
      for (const t of obj.trees) {
        x0 = Math.min(x0, t.x - t.r); y0 = Math.min(y0, t.y - t.r);
        x1 = Math.max(x1, t.x + t.r); y1 = Math.max(y1, t.y + t.r);
      }
      const poly = toReal([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], ox, oy);
      out.push({ id, kind: site.kind, polygon: poly, bbox: bboxOf(poly, 0.5) });
    } else if (site.kind === 'stockpile' && obj.pile) {
      const { base, top } = stockpilePolygons(obj.pile);
      const poly = toReal(base, ox, oy);
      out.push({ id, kind: site.kind, polygon: poly, bbox: bboxOf(poly, 0.5), core: toReal(top, ox, oy), expectedDz: obj.pile.h });
    }
  }
  return out;
}

function buildingTruth(B: Building, ox: number, oy: number): BuildingTruth {
  return {
    id: B.id,
    polygon: toReal(buildingPolygon(B), ox, oy),
    roof: B.roof === 0 ? 'flat' : B.roof === 1 ? 'gable' : 'hip',
    baseZ: B.zb, eaveZ: B.zb + B.eave, ridgeZ: B.zb + B.ridge,
  };
}

/** Ground-truth model of a scene (terrain, water, roads, buildings) in real coordinates. */
export function sceneTruth(opts: SceneOptions): SceneTruth {
  const r = resolve(opts);
  const m = new SceneModel(r.seed, r.extent, r.epoch);
  const [ox, oy] = r.origin;
  const E = r.extent;
  return {
    info: infoFor(r, m),
    groundZ: (x, y) => m.groundZ(x - ox, y - oy),
    isWater: (x, y) => m.isWater(x - ox, y - oy),
    waterLevel: m.lake ? m.lake.level : null,
    roadDistance: (x, y) => m.roadDist(x - ox, y - oy),
    buildings() {
      const res: BuildingTruth[] = [];
      const n = Math.ceil(E / CELL);
      for (let cx = 0; cx < n; cx++) {
        for (let cy = 0; cy < n; cy++) {
          for (const B of m.cellAt(cx * CELL + 1, cy * CELL + 1).buildings) res.push(buildingTruth(B, ox, oy));
        }
      }
      return res;
    },
    buildingAt(x, y) {
      const lx = x - ox, ly = y - oy;
      for (const B of m.cellAt(lx, ly).buildings) if (insideBuilding(B, lx, ly)) return buildingTruth(B, ox, oy);
      return null;
    },
  };
}

/** Point-in-polygon (even-odd), for tests and consumers of the ground truth. */
export function pointInPolygon(x: number, y: number, poly: readonly (readonly [number, number])[]): boolean {
  let inside = false;
  for (let i = 0, j = poly.length - 1; i < poly.length; j = i++) {
    const [xi, yi] = poly[i], [xj, yj] = poly[j];
    if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) inside = !inside;
  }
  return inside;
}

void MAX_OBJECT_HEIGHT;
