/**
 * The deterministic world model: terrain, lake, roads, and the objects of every cell.
 * Everything here is a pure function of (seed, extent, epoch) and of coordinates, so any
 * tile of the world can be generated independently and objects agree across tile borders.
 *
 * Coordinates in this module are LOCAL metres: (0,0) is the scene origin (south-west corner),
 * the scene covers [0, extent] x [0, extent]. Real coordinates = local + origin.
 */
import { Fbm } from './noise.ts';
import { Rng, hash3, hash4, mix32, seed32 } from './rng.ts';

/** Side of one world cell (land-use parcel) in metres. Objects never cross their cell. */
export const CELL = 48;
/** Half width of the asphalt of a road. */
export const ROAD_HALF = 3.5;
/** Width of the blended shoulder beside the asphalt. */
export const ROAD_SHOULDER = 4;
/** Upper bound of any object height above its base (used for ray-trace search windows). */
export const MAX_OBJECT_HEIGHT = 36;
/** Stockpile height (epoch 2). */
export const STOCKPILE_HEIGHT = 5.0;
/** Terrain raster tile size (nodes every 1 m). */
const TILE = 32;

export type CellKind = 'building' | 'trees' | 'grass' | 'open';
export type ChangeSiteKind = 'building-demolished' | 'trees-felled' | 'building-new' | 'stockpile';

export interface Building {
  id: number;
  /** Centre, local metres. */
  bx: number; by: number;
  /** Orientation: u axis = (c, s), v axis = (-s, c). */
  c: number; s: number;
  /** Half sizes along u and v (b <= a). */
  a: number; b: number;
  /** L-shape: the quadrant su*u > cu && sv*v > cv is cut away. */
  notch: boolean; su: number; sv: number; cu: number; cv: number;
  /** 0 flat, 1 gable (ridge along u), 2 hip. */
  roof: 0 | 1 | 2;
  eave: number; pitch: number;
  /** Maximum roof height above base. */
  ridge: number;
  /** Base (floor) elevation. */
  zb: number;
  /** Bounding radius around the centre. */
  R: number;
  /** Roof material: 0 flat membrane/gravel, 1 red tiles, 2 anthracite tiles. */
  mat: number;
}

export interface Tree {
  x: number; y: number;
  r: number; r2: number;
  /** Absolute elevations of crown base and top, and (ellipsoid) centre/half height. */
  zBase: number; zTop: number; zc: number; ha: number;
  cone: boolean;
  /** Probability that a pulse through the crown reaches the ground. */
  gap: number;
}

export interface Shrub { x: number; y: number; r: number; r2: number; h: number }

export interface Car { x: number; y: number; c: number; s: number; zg: number; color: number }

export interface Stockpile {
  x: number; y: number; c: number; s: number;
  /** Half sizes of the flat top (u, v), horizontal run of the side slopes, height. */
  ta: number; tb: number; run: number; h: number;
}

export interface Cell {
  cx: number; cy: number;
  kind: CellKind;
  soil: boolean;
  buildings: Building[];
  trees: Tree[];
  shrubs: Shrub[];
  cars: Car[];
}

export interface RoadFamily {
  /** Unit normal of the road lines. */
  nx: number; ny: number;
  /** n·p of one line, and spacing between parallel lines. */
  off: number; spacing: number;
}

export interface Lake {
  x: number; y: number; R: number;
  p1: number; p2: number;
  /** Water surface elevation. */
  level: number;
  /** Squared radius inside which the lake can change the terrain (s < 2). */
  outer2: number;
  /** Max radius of the shoreline. */
  rMax: number;
}

export interface ChangeSite {
  kind: ChangeSiteKind;
  cx: number; cy: number;
}

export interface Strip {
  index: number;
  /** Swath centre x (nadir), half width, flying height above ground (nominal). */
  cx: number; halfWidth: number; H: number;
  /** Clipped swath [x0, x1] inside the extent. */
  x0: number; x1: number;
  /** +1: flies north (y increasing), -1: flies south. */
  dir: 1 | -1;
}

function smoothstep(e0: number, e1: number, x: number): number {
  let t = (x - e0) / (e1 - e0);
  t = t < 0 ? 0 : t > 1 ? 1 : t;
  return t * t * (3 - 2 * t);
}

export function defaultExtent(points: number): number {
  // ~9 points / m² (all returns, overlap included).
  return Math.max(4, Math.sqrt(Math.max(points, 1) / 9));
}

export class SceneModel {
  readonly seed: number;
  readonly epoch: 1 | 2;
  readonly extent: number;
  readonly terrainFbm: Fbm;
  readonly z0: number;
  readonly amp: number;
  readonly gx: number;
  readonly gy: number;
  readonly roads: RoadFamily[] = [];
  readonly lake: Lake | null = null;
  readonly strips: Strip[] = [];
  readonly stripSpacing: number;
  readonly sites: ChangeSite[] = [];
  private readonly siteByKey = new Map<number, ChangeSite>();
  readonly piles: Stockpile[] = [];
  private readonly cells = new Map<number, Cell>();
  private lastCell: Cell | null = null;
  private lastCx = 0x7fffffff;
  private lastCy = 0x7fffffff;

  constructor(seed: number, extent: number, epoch: 1 | 2) {
    this.seed = seed32(seed);
    this.epoch = epoch;
    this.extent = extent;
    const E = extent;
    const rng = new Rng(hash3(this.seed, 0x5ce7e, 1));

    // --- terrain: regional tilt + multi-octave noise. Relief scales with extent.
    const L0 = Math.max(E, 150) * 0.8;
    const octaves = Math.max(3, Math.min(8, Math.ceil(Math.log2(L0 / 12))));
    this.terrainFbm = new Fbm(mix32(this.seed ^ 0x7e77a1), L0, octaves, 0.45);
    this.amp = Math.min(80, Math.max(4, 0.07 * E));
    this.z0 = 280 + rng.next() * 200;
    const slope = 0.005 + rng.next() * 0.02;
    const sa = rng.next() * Math.PI * 2;
    this.gx = slope * Math.cos(sa);
    this.gy = slope * Math.sin(sa);

    // --- roads: two families of parallel straight roads, one line of each near the centre.
    const theta = (rng.next() - 0.5) * (Math.PI / 6); // road direction, ±15° from east
    if (E >= 60) {
      const cxy = E / 2;
      const shiftA = (rng.next() - 0.5) * 0.1 * E;
      const nAx = -Math.sin(theta), nAy = Math.cos(theta);
      this.roads.push({ nx: nAx, ny: nAy, off: nAx * cxy + nAy * cxy + shiftA, spacing: Math.max(450, 0.6 * E) });
      if (E >= 150) {
        const shiftB = (rng.next() - 0.5) * 0.1 * E;
        const nBx = Math.cos(theta), nBy = Math.sin(theta);
        this.roads.push({ nx: nBx, ny: nBy, off: nBx * cxy + nBy * cxy + shiftB, spacing: Math.max(650, 0.8 * E) });
      }
    }
    this.roadAngle = theta;

    // --- lake: away from the roads, inside the extent.
    if (E >= 40) {
      let R = Math.min(250, Math.max(6, 0.07 * E));
      let best: [number, number, number] | null = null; // x, y, clearance
      for (let i = 0; i < 64; i++) {
        const lx = E * (0.15 + 0.7 * rng.next());
        const ly = E * (0.15 + 0.7 * rng.next());
        let clear = Math.min(lx, ly, E - lx, E - ly) - 2;
        for (const r of this.roads) clear = Math.min(clear, Math.abs(this.roadDistFamily(r, lx, ly)) - ROAD_HALF - ROAD_SHOULDER - 3);
        if (!best || clear > best[2]) best = [lx, ly, clear];
        if (clear > R * 1.75) break;
      }
      if (best && best[2] > 6) {
        R = Math.min(R, best[2] / 1.75);
        const p1 = rng.next() * Math.PI * 2, p2 = rng.next() * Math.PI * 2;
        // water level: a bit below the lowest surrounding terrain
        let level = Infinity;
        for (const sr of [1.25, 1.6, 2.0]) {
          for (let k = 0; k < 48; k++) {
            const a = (k / 48) * Math.PI * 2;
            const rr = R * (1 + 0.18 * Math.sin(3 * a + p1) + 0.1 * Math.sin(5 * a + p2)) * sr;
            level = Math.min(level, this.terrainBase(best[0] + rr * Math.cos(a), best[1] + rr * Math.sin(a)));
          }
        }
        const rMax = R * 1.28;
        (this as { lake: Lake | null }).lake = {
          x: best[0], y: best[1], R, p1, p2, level: level - 0.3, outer2: (rMax * 2) * (rMax * 2), rMax,
        };
      }
    }

    // --- flight strips (north-south flight lines, serpentine).
    const nStrips = Math.max(3, Math.ceil(E / 400));
    this.stripSpacing = E / nStrips;
    const halfFov = (17 * Math.PI) / 180;
    for (let s = 0; s < nStrips; s++) {
      const cx = (s + 0.5) * this.stripSpacing;
      const halfWidth = this.stripSpacing * 0.675; // swath = 1.35 × spacing → ~26% side overlap
      this.strips.push({
        index: s, cx, halfWidth, H: halfWidth / Math.tan(halfFov),
        x0: Math.max(0, cx - halfWidth), x1: Math.min(E, cx + halfWidth),
        dir: s % 2 === 0 ? 1 : -1,
      });
    }

    // --- change sites (the same in both epochs; applied in epoch 2).
    this.pickChangeSites();
    if (epoch === 2) {
      for (const site of this.sites) {
        if (site.kind === 'stockpile') this.piles.push(this.stockpileFor(site.cx, site.cy));
      }
    }
  }

  readonly roadAngle: number;

  // ------------------------------------------------------------------ terrain

  terrainBase(x: number, y: number): number {
    return this.z0 + this.gx * x + this.gy * y + this.amp * this.terrainFbm.at(x, y);
  }

  /** Signed distance to the nearest road line of one family. */
  roadDistFamily(r: RoadFamily, x: number, y: number): number {
    const q = r.nx * x + r.ny * y - r.off;
    return q - Math.round(q / r.spacing) * r.spacing;
  }

  /** Distance to the nearest road centreline (Infinity when the scene has no road). */
  roadDist(x: number, y: number): number {
    let d = Infinity;
    for (let i = 0; i < this.roads.length; i++) {
      const v = Math.abs(this.roadDistFamily(this.roads[i], x, y));
      if (v < d) d = v;
    }
    return d;
  }

  /** Normalised lake radius coordinate s (< 1 is water); large when far away. */
  lakeS(x: number, y: number): number {
    const L = this.lake;
    if (!L) return 1e9;
    const dx = x - L.x, dy = y - L.y;
    const d2 = dx * dx + dy * dy;
    if (d2 >= L.outer2) return 1e9;
    const a = Math.atan2(dy, dx);
    return Math.sqrt(d2) / (L.R * (1 + 0.18 * Math.sin(3 * a + L.p1) + 0.1 * Math.sin(5 * a + L.p2)));
  }

  isWater(x: number, y: number): boolean {
    return this.lakeS(x, y) < 1;
  }

  /** Bare-earth elevation without stockpiles (identical in both epochs). */
  terrainZ(x: number, y: number): number {
    let h = this.terrainBase(x, y);
    const L = this.lake;
    if (L) {
      const dx = x - L.x, dy = y - L.y;
      if (dx * dx + dy * dy < L.outer2) {
        const s = this.lakeS(x, y);
        const w = 1 - smoothstep(1.2, 2.0, s);
        if (w > 0) {
          const bank = L.level + (s - 1) * L.R * 0.25;
          h += (bank - h) * w;
        }
      }
    }
    for (let i = 0; i < this.roads.length; i++) {
      const r = this.roads[i];
      const d = this.roadDistFamily(r, x, y);
      const ad = d < 0 ? -d : d;
      if (ad < ROAD_HALF + ROAD_SHOULDER) {
        const w = 1 - smoothstep(ROAD_HALF + 0.5, ROAD_HALF + ROAD_SHOULDER, ad);
        const hp = this.terrainBase(x - r.nx * d, y - r.ny * d);
        h += (hp - h) * w;
      }
    }
    return h;
  }

  /**
   * Terrain as the bilinear interpolant of terrainZ sampled on a 1 m node grid (cached in
   * 32 m tiles). This IS the bare-earth surface of the scene (the generator and the ground
   * truth both use it); it differs from terrainZ by millimetres.
   */
  terrainAt(x: number, y: number): number {
    if (this.exactTerrain) return this.terrainZ(x, y);
    const fx = Math.floor(x), fy = Math.floor(y);
    const tx = Math.floor(fx / TILE), ty = Math.floor(fy / TILE);
    let tile: Float32Array;
    if (tx === this.lastTx && ty === this.lastTy) tile = this.lastTile as Float32Array;
    else {
      tile = this.tileFor(tx, ty);
    }
    const k = (fy - ty * TILE) * (TILE + 1) + (fx - tx * TILE);
    const u = x - fx, v = y - fy;
    const a = tile[k], b = tile[k + 1], c = tile[k + TILE + 1], d = tile[k + TILE + 2];
    const ab = a + (b - a) * u;
    return ab + (c + (d - c) * u - ab) * v;
  }

  private tileFor(tx: number, ty: number): Float32Array {
    const key = (tx + 32768) * 65536 + (ty + 32768);
    let t = this.tiles.get(key);
    if (!t) {
      if (this.tiles.size >= 8192) this.tiles.clear();
      t = new Float32Array((TILE + 1) * (TILE + 1));
      const x0 = tx * TILE, y0 = ty * TILE;
      for (let j = 0, k = 0; j <= TILE; j++) for (let i = 0; i <= TILE; i++, k++) t[k] = this.terrainZ(x0 + i, y0 + j);
      this.tiles.set(key, t);
    }
    this.lastTx = tx; this.lastTy = ty; this.lastTile = t;
    return t;
  }

  /** When true, terrainAt evaluates the exact function (no raster cache; for scattered queries). */
  exactTerrain = false;
  private readonly tiles = new Map<number, Float32Array>();
  private lastTx = 0x7fffffff;
  private lastTy = 0x7fffffff;
  private lastTile: Float32Array | null = null;

  /** Height of the stockpile(s) above the terrain at (x, y) (epoch 2 only; else 0). */
  pileHeight(x: number, y: number): number {
    let best = 0;
    for (let i = 0; i < this.piles.length; i++) {
      const p = this.piles[i];
      const dx = x - p.x, dy = y - p.y;
      const u = Math.abs(dx * p.c + dy * p.s) - p.ta;
      const v = Math.abs(-dx * p.s + dy * p.c) - p.tb;
      const m = u > v ? u : v;
      if (m >= p.run) continue;
      const h = m <= 0 ? p.h : p.h * (1 - m / p.run);
      if (h > best) best = h;
    }
    return best;
  }

  /** Ground surface elevation (bare earth, incl. epoch-2 stockpiles). */
  groundZ(x: number, y: number): number {
    const h = this.terrainAt(x, y);
    return this.piles.length ? h + this.pileHeight(x, y) : h;
  }

  // ------------------------------------------------------------------ layout helpers

  /** Whether a disc of radius r at (x, y) keeps clear of roads and the lake (+ margin). */
  clearOf(x: number, y: number, r: number, margin = 1): boolean {
    if (this.roadDist(x, y) < r + ROAD_HALF + ROAD_SHOULDER + margin) return false;
    const L = this.lake;
    if (L) {
      const dx = x - L.x, dy = y - L.y;
      const lim = L.rMax * 1.35 + r + margin;
      if (dx * dx + dy * dy < lim * lim) return false;
    }
    return true;
  }

  /** Whether the whole cell square at (x0, y0) keeps clear of roads (+ shoulder) and the lake. */
  private squareClear(x0: number, y0: number): boolean {
    const half = CELL / 2, xc = x0 + half, yc = y0 + half;
    for (const r of this.roads) {
      const support = half * (Math.abs(r.nx) + Math.abs(r.ny));
      if (Math.abs(this.roadDistFamily(r, xc, yc)) < support + ROAD_HALF + ROAD_SHOULDER + 1) return false;
    }
    const L = this.lake;
    if (L) {
      const dx = Math.max(Math.abs(L.x - xc) - half, 0), dy = Math.max(Math.abs(L.y - yc) - half, 0);
      const lim = L.rMax * 1.35 + 1;
      if (dx * dx + dy * dy < lim * lim) return false;
    }
    return true;
  }

  private siteKey(cx: number, cy: number): number {
    return (cx + 32768) * 65536 + (cy + 32768);
  }

  private pickChangeSites(): void {
    const E = this.extent;
    const n = Math.floor(E / CELL);
    const cand: { cx: number; cy: number; h: number }[] = [];
    const half = CELL / 2;
    for (let cx = 0; cx < n; cx++) {
      for (let cy = 0; cy < n; cy++) {
        const x0 = cx * CELL, y0 = cy * CELL;
        if (x0 < 2 || y0 < 2 || x0 + CELL > E - 2 || y0 + CELL > E - 2) continue;
        if (!this.squareClear(x0, y0)) continue;
        cand.push({ cx, cy, h: hash4(this.seed, cx, cy, 0xc4a6) });
      }
    }
    cand.sort((p, q) => p.h - q.h);
    const kinds: ChangeSiteKind[] = ['building-demolished', 'trees-felled', 'building-new', 'stockpile'];
    const chosen: { cx: number; cy: number }[] = [];
    for (const c of cand) {
      if (chosen.length >= kinds.length) break;
      // keep sites apart (no shared edge)
      if (chosen.some((o) => Math.abs(o.cx - c.cx) + Math.abs(o.cy - c.cy) <= 1)) continue;
      chosen.push(c);
    }
    for (let i = 0; i < chosen.length; i++) {
      const site: ChangeSite = { kind: kinds[i], cx: chosen[i].cx, cy: chosen[i].cy };
      this.sites.push(site);
      this.siteByKey.set(this.siteKey(site.cx, site.cy), site);
    }
  }

  siteAt(cx: number, cy: number): ChangeSite | undefined {
    return this.siteByKey.get(this.siteKey(cx, cy));
  }

  stockpileFor(cx: number, cy: number): Stockpile {
    const rng = new Rng(hash4(this.seed, cx, cy, 0x57c0));
    const ang = this.roadAngle + (rng.next() - 0.5) * 0.6;
    return {
      x: (cx + 0.5) * CELL + (rng.next() - 0.5) * 4,
      y: (cy + 0.5) * CELL + (rng.next() - 0.5) * 4,
      c: Math.cos(ang), s: Math.sin(ang),
      ta: 6 + rng.next() * 2, tb: 4 + rng.next() * 1.5,
      run: STOCKPILE_HEIGHT / 0.8, // 0.8 slope (~39°, angle of repose)
      h: STOCKPILE_HEIGHT,
    };
  }

  // ------------------------------------------------------------------ cells

  cellAt(x: number, y: number): Cell {
    const cx = Math.floor(x / CELL), cy = Math.floor(y / CELL);
    if (cx === this.lastCx && cy === this.lastCy) return this.lastCell as Cell;
    const key = this.siteKey(cx, cy);
    let c = this.cells.get(key);
    if (!c) {
      if (this.cells.size > 50000) this.cells.clear();
      c = this.makeCell(cx, cy);
      this.cells.set(key, c);
    }
    this.lastCx = cx; this.lastCy = cy; this.lastCell = c;
    return c;
  }

  /** Random building of the given rng inside cell (x0, y0), or null if it cannot be placed. */
  private makeBuilding(rng: Rng, x0: number, y0: number, size: number, big: boolean, id: number): Building | null {
    for (let attempt = 0; attempt < 8; attempt++) {
      const shrink = 1 - attempt * 0.08;
      let a: number, b: number;
      if (big) { a = rng.range(8, 15) * shrink; b = rng.range(6, 12) * shrink; }
      else { a = rng.range(4, 7.5) * shrink; b = rng.range(3.5, 5.5) * shrink; }
      if (b > a) { const t = a; a = b; b = t; }
      const R = Math.sqrt(a * a + b * b);
      const m = 1.5;
      const lo = R + m, hi = size - R - m;
      if (hi < lo) continue;
      const bx = x0 + rng.range(lo, hi), by = y0 + rng.range(lo, hi);
      if (!this.clearOf(bx, by, R, 1)) continue;
      // the whole footprint inside the extent (slanted rays then always hit inside the scene)
      const E = this.extent;
      if (bx - R < 0 || by - R < 0 || bx + R > E || by + R > E) continue;
      const ang = this.roadAngle + (rng.next() < 0.6 ? 0 : Math.PI / 2) + (rng.next() - 0.5) * 0.15;
      const notch = rng.next() < 0.3;
      const su = rng.next() < 0.5 ? -1 : 1, sv = rng.next() < 0.5 ? -1 : 1;
      const cu = a * rng.range(-0.1, 0.35), cv = b * rng.range(-0.1, 0.35);
      let roof: 0 | 1 | 2, eave: number, pitch: number, mat: number;
      if (big) {
        roof = 0; pitch = 0; mat = 0;
        const r = rng.next();
        eave = 6 + 24 * r * r;
      } else {
        roof = notch ? (rng.next() < 0.3 ? 0 : 2) : (rng.next() < 0.6 ? 1 : rng.next() < 0.7 ? 2 : 0);
        eave = rng.range(3.5, 7);
        if (roof === 0) eave += 0.5; // flat roofs: at least 4 m
        pitch = roof === 0 ? 0 : rng.range(0.55, 1.0);
        mat = roof === 0 ? 0 : rng.next() < 0.7 ? 1 : 2;
      }
      const ridge = eave + pitch * b;
      return {
        id, bx, by, c: Math.cos(ang), s: Math.sin(ang), a, b, notch, su, sv, cu, cv,
        roof, eave, pitch, ridge, zb: this.terrainZ(bx, by), R, mat,
      };
    }
    return null;
  }

  private makeTree(rng: Rng, x0: number, y0: number, avoid: Building[]): Tree | null {
    for (let attempt = 0; attempt < 6; attempt++) {
      const r = rng.range(1.5, 5.5);
      const height = Math.min(26, Math.max(6, r * rng.range(2.2, 4.5)));
      const x = x0 + rng.range(r + 1, CELL - r - 1), y = y0 + rng.range(r + 1, CELL - r - 1);
      if (!this.clearOf(x, y, r, 1)) continue;
      if (avoid.some((B) => (x - B.bx) ** 2 + (y - B.by) ** 2 < (B.R + r + 1.5) ** 2)) continue;
      const cone = rng.next() < 0.4;
      const g0 = this.terrainZ(x, y);
      const zTop = g0 + height;
      const zBase = g0 + height * rng.range(cone ? 0.15 : 0.25, cone ? 0.3 : 0.5);
      return {
        x, y, r, r2: r * r, zBase, zTop, zc: (zBase + zTop) / 2, ha: (zTop - zBase) / 2, cone,
        gap: rng.range(cone ? 0.25 : 0.3, cone ? 0.45 : 0.6),
      };
    }
    return null;
  }

  private makeShrub(rng: Rng, x0: number, y0: number, avoid: Building[]): Shrub | null {
    const r = rng.range(0.5, 2.2);
    const x = x0 + rng.range(r + 0.5, CELL - r - 0.5), y = y0 + rng.range(r + 0.5, CELL - r - 0.5);
    if (!this.clearOf(x, y, r, 0.5)) return null;
    if (avoid.some((B) => (x - B.bx) ** 2 + (y - B.by) ** 2 < (B.R + r + 1) ** 2)) return null;
    const h = Math.min(4, r * rng.range(0.5, 1.6));
    return { x, y, r, r2: r * r, h };
  }

  private makeCars(rng: Rng, x0: number, y0: number, cars: Car[]): void {
    for (const r of this.roads) {
      // intersection of the road lines of this family with the cell, shrunk by 3 m
      const dx = -r.ny, dy = r.nx; // road direction
      const cxm = x0 + CELL / 2, cym = y0 + CELL / 2;
      const dc = this.roadDistFamily(r, cxm, cym);
      if (Math.abs(dc) > CELL) continue;
      // foot point of the nearest line from the cell centre
      const fx = cxm - r.nx * dc, fy = cym - r.ny * dc;
      const n = Math.floor(rng.next() * 3.2);
      for (let i = 0; i < n; i++) {
        const along = rng.range(-CELL, CELL);
        const lane = rng.next() < 0.5 ? -1 : 1;
        const x = fx + dx * along + r.nx * lane * 1.75;
        const y = fy + dy * along + r.ny * lane * 1.75;
        if (x < x0 + 3 || x > x0 + CELL - 3 || y < y0 + 3 || y > y0 + CELL - 3) continue;
        if (cars.some((o) => (o.x - x) ** 2 + (o.y - y) ** 2 < 36)) continue;
        const ang = Math.atan2(dy, dx) + (rng.next() - 0.5) * 0.05;
        cars.push({ x, y, c: Math.cos(ang), s: Math.sin(ang), zg: this.terrainZ(x, y), color: rng.int(5) });
      }
    }
  }

  makeCell(cx: number, cy: number, epoch: 1 | 2 = this.epoch): Cell {
    const rng = new Rng(hash3(this.seed, cx, cy));
    const x0 = cx * CELL, y0 = cy * CELL;
    const site = this.siteAt(cx, cy);
    const r = rng.next();
    let kind: CellKind = r < 0.42 ? 'building' : r < 0.7 ? 'trees' : r < 0.9 ? 'grass' : 'open';
    if (site) {
      kind = site.kind === 'building-demolished' ? 'building' : site.kind === 'trees-felled' ? 'trees' : 'open';
    }
    const cell: Cell = { cx, cy, kind, soil: rng.next() < 0.2, buildings: [], trees: [], shrubs: [], cars: [] };
    const idBase = ((cx & 0xffff) * 65536 + (cy & 0xffff)) * 8;
    const B = cell.buildings;
    if (kind === 'building') {
      if (rng.next() < 0.3 && !site) {
        // one large flat-roofed building (commercial / apartment block)
        const b = this.makeBuilding(rng, x0, y0, CELL, true, idBase);
        if (b) B.push(b);
      } else {
        // residential: up to four houses on 24 m lots
        const half = CELL / 2;
        for (let q = 0; q < 4; q++) {
          if (rng.next() < 0.2 && !(site && B.length === 0 && q === 3)) continue;
          const b = this.makeBuilding(rng, x0 + (q & 1) * half, y0 + (q >> 1) * half, half, false, idBase + q);
          if (b) B.push(b);
        }
      }
      const nt = rng.int(5), ns = rng.int(6);
      for (let i = 0; i < nt; i++) { const t = this.makeTree(rng, x0, y0, B); if (t) cell.trees.push(t); }
      for (let i = 0; i < ns; i++) { const s = this.makeShrub(rng, x0, y0, B); if (s) cell.shrubs.push(s); }
    } else if (kind === 'trees') {
      const nt = 12 + rng.int(22), ns = rng.int(8);
      for (let i = 0; i < nt; i++) { const t = this.makeTree(rng, x0, y0, B); if (t) cell.trees.push(t); }
      for (let i = 0; i < ns; i++) { const s = this.makeShrub(rng, x0, y0, B); if (s) cell.shrubs.push(s); }
    } else if (kind === 'grass') {
      const nt = rng.int(4), ns = 4 + rng.int(12);
      for (let i = 0; i < nt; i++) { const t = this.makeTree(rng, x0, y0, B); if (t) cell.trees.push(t); }
      for (let i = 0; i < ns; i++) { const s = this.makeShrub(rng, x0, y0, B); if (s) cell.shrubs.push(s); }
    }
    if (this.roads.length) this.makeCars(rng, x0, y0, cell.cars);

    // --- epoch-2 changes
    if (site && epoch === 2) {
      if (site.kind === 'building-demolished') cell.buildings = B.slice(1);
      else if (site.kind === 'trees-felled') cell.trees = [];
      else if (site.kind === 'building-new') {
        const b = this.newBuildingFor(site);
        if (b) cell.buildings = [b];
      }
    }
    return cell;
  }

  private newBuildingFor(site: ChangeSite): Building | null {
    const rng = new Rng(hash4(this.seed, site.cx, site.cy, 0xb11d));
    return this.makeBuilding(rng, site.cx * CELL, site.cy * CELL, CELL, rng.next() < 0.5,
      ((site.cx & 0xffff) * 65536 + (site.cy & 0xffff)) * 8 + 7);
  }

  /** The change site's changed objects: epoch-1 demolished building / felled trees, epoch-2 new building or pile. */
  siteObjects(site: ChangeSite): { buildings: Building[]; trees: Tree[]; pile: Stockpile | null } {
    if (site.kind === 'building-new') {
      const b = this.newBuildingFor(site);
      return { buildings: b ? [b] : [], trees: [], pile: null };
    }
    if (site.kind === 'stockpile') return { buildings: [], trees: [], pile: this.stockpileFor(site.cx, site.cy) };
    const e1 = this.makeCell(site.cx, site.cy, 1);
    return {
      buildings: site.kind === 'building-demolished' ? e1.buildings.slice(0, 1) : [],
      trees: site.kind === 'trees-felled' ? e1.trees : [],
      pile: null,
    };
  }
}
// ---------------------------------------------------------------------- building geometry

/** Point-in-footprint test in world-local metres. */
export function insideBuilding(B: Building, x: number, y: number): boolean {
  const dx = x - B.bx, dy = y - B.by;
  const u = dx * B.c + dy * B.s;
  const v = -dx * B.s + dy * B.c;
  if (u > B.a || u < -B.a || v > B.b || v < -B.b) return false;
  if (B.notch && B.su * u > B.cu && B.sv * v > B.cv) return false;
  return true;
}

/** Roof height above the building base at a point (assumed inside the footprint). */
export function roofHeight(B: Building, x: number, y: number): number {
  if (B.roof === 0) return B.eave;
  const dx = x - B.bx, dy = y - B.by;
  const u = dx * B.c + dy * B.s;
  const v = -dx * B.s + dy * B.c;
  const db = B.b - Math.abs(v);
  if (B.roof === 1) return B.eave + B.pitch * (db > 0 ? db : 0);
  let d = B.a - Math.abs(u);
  if (db < d) d = db;
  if (B.notch) {
    const un = B.su * u, vn = B.sv * v;
    let dn: number;
    if (un <= B.cu && vn <= B.cv) dn = Math.max(B.cu - un, B.cv - vn);
    else if (un > B.cu) dn = B.cv - vn;
    else dn = B.cu - un;
    if (dn < d) d = dn;
  }
  return B.eave + B.pitch * (d > 0 ? d : 0);
}

/** Footprint polygon (local metres, counter-clockwise). */
export function buildingPolygon(B: Building): [number, number][] {
  let uv: [number, number][];
  if (!B.notch) uv = [[-B.a, -B.b], [B.a, -B.b], [B.a, B.b], [-B.a, B.b]];
  else {
    uv = [[-B.a, -B.b], [B.a, -B.b], [B.a, B.cv], [B.cu, B.cv], [B.cu, B.b], [-B.a, B.b]]
      .map(([u, v]) => [u * B.su, v * B.sv] as [number, number]);
    if (B.su * B.sv < 0) uv.reverse();
  }
  return uv.map(([u, v]) => [B.bx + u * B.c - v * B.s, B.by + u * B.s + v * B.c]);
}

export function stockpilePolygons(p: Stockpile): { base: [number, number][]; top: [number, number][] } {
  const rect = (ha: number, hb: number): [number, number][] =>
    ([[-ha, -hb], [ha, -hb], [ha, hb], [-ha, hb]] as [number, number][]).map(([u, v]) => [p.x + u * p.c - v * p.s, p.y + u * p.s + v * p.c]);
  return { base: rect(p.ta + p.run, p.tb + p.run), top: rect(p.ta, p.tb) };
}
