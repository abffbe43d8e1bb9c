/**
 * Change detection over XY tiles, so that it runs on several threads with results that do not depend on
 * their number: the tile layout follows from the data alone, each core point is computed in exactly one
 * tile, and a tile holds every point of both epochs its cores can reach (the halo), in a fixed order.
 */
import { buildGrid, nearest } from './grid.ts';
import { m3c2 } from './m3c2.ts';

/** Interleaved xyz binned into XY tiles (stable: stream order within a tile). */
export class TiledCloud {
  /** Point indices tile by tile; tile t holds order[start[t]..start[t+1]). */
  readonly order: Int32Array;
  readonly start: Int32Array;

  constructor(readonly xyz: Float64Array, readonly layout: TileLayout) {
    const n = Math.floor(xyz.length / 3);
    const tiles = layout.nx * layout.ny;
    const key = new Int32Array(n);
    this.start = new Int32Array(tiles + 1);
    for (let i = 0; i < n; i++) {
      const k = layout.tileOf(xyz[3 * i], xyz[3 * i + 1]);
      key[i] = k;
      this.start[k + 1]++;
    }
    for (let k = 0; k < tiles; k++) this.start[k + 1] += this.start[k];
    const fill = this.start.slice(0, tiles);
    this.order = new Int32Array(n);
    for (let i = 0; i < n; i++) this.order[fill[key[i]]++] = i;
  }

  /** Indices of tile t's own points. */
  own(t: number): Int32Array {
    return this.order.subarray(this.start[t], this.start[t + 1]);
  }

  /**
   * Tile t's points, then every other point within `halo` (XY, box) of its rectangle, tile by tile:
   * interleaved xyz and their indices.
   */
  gather(t: number, halo: number): { xyz: Float64Array; idx: Int32Array; own: number } {
    const L = this.layout, xyz = this.xyz;
    const [x0, y0, x1, y1] = L.rect(t);
    const ex0 = x0 - halo, ey0 = y0 - halo, ex1 = x1 + halo, ey1 = y1 + halo;
    const ti = t % L.nx, tj = (t - ti) / L.nx;
    const di = Math.ceil(halo / L.w), dj = Math.ceil(halo / L.h);
    const pick: number[] = [];
    for (let j = Math.max(0, tj - dj); j <= Math.min(L.ny - 1, tj + dj); j++) {
      for (let i = Math.max(0, ti - di); i <= Math.min(L.nx - 1, ti + di); i++) {
        const u = i + L.nx * j;
        if (u === t) continue;
        for (let s = this.start[u], e = this.start[u + 1]; s < e; s++) {
          const p = this.order[s];
          const x = xyz[3 * p], y = xyz[3 * p + 1];
          if (x >= ex0 && x <= ex1 && y >= ey0 && y <= ey1) pick.push(p);
        }
      }
    }
    const own = this.own(t);
    const idx = new Int32Array(own.length + pick.length);
    idx.set(own);
    idx.set(pick, own.length);
    const out = new Float64Array(3 * idx.length);
    for (let k = 0; k < idx.length; k++) {
      const p = idx[k];
      out[3 * k] = xyz[3 * p]; out[3 * k + 1] = xyz[3 * p + 1]; out[3 * k + 2] = xyz[3 * p + 2];
    }
    return { xyz: out, idx, own: own.length };
  }
}

/** A grid of equal XY tiles over a rectangle; points outside go to the border tiles. */
export class TileLayout {
  readonly nx: number;
  readonly ny: number;
  readonly w: number;
  readonly h: number;

  /** Tiles of at least `minSide` and about `perTile` of `points` each, over [x0, x1] × [y0, y1]. */
  constructor(readonly x0: number, readonly y0: number, x1: number, y1: number, points: number, perTile: number, minSide: number) {
    const W = Math.max(x1 - x0, 1e-9), H = Math.max(y1 - y0, 1e-9);
    const side = Math.max(minSide, Math.sqrt((W * H * perTile) / Math.max(1, points)));
    this.nx = Math.max(1, Math.min(1024, Math.round(W / side)));
    this.ny = Math.max(1, Math.min(1024, Math.round(H / side)));
    this.w = W / this.nx;
    this.h = H / this.ny;
  }

  tileOf(x: number, y: number): number {
    const i = Math.min(this.nx - 1, Math.max(0, Math.floor((x - this.x0) / this.w)));
    const j = Math.min(this.ny - 1, Math.max(0, Math.floor((y - this.y0) / this.h)));
    return i + this.nx * j;
  }

  rect(t: number): [number, number, number, number] {
    const i = t % this.nx, j = (t - i) / this.nx;
    return [this.x0 + i * this.w, this.y0 + j * this.h, this.x0 + (i + 1) * this.w, this.y0 + (j + 1) * this.h];
  }
}

/**
 * One core per occupied voxel of side `spacing` (its point of lowest index), and for every point the core
 * of its voxel: what carries the cores' results to all points (a point is at most a voxel diagonal from
 * its core). Points are binned into XY columns by a stable counting sort, then each column into z slices
 * through a scratch table (no sorting). Cores come column by column, bottom slice first.
 */
export function voxelCores(xyz: Float64Array, spacing: number): { cores: Int32Array; coreOf: Int32Array } {
  const n = Math.floor(xyz.length / 3);
  let x0 = Infinity, y0 = Infinity, z0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (let i = 0; i < n; i++) {
    const x = xyz[3 * i], y = xyz[3 * i + 1], z = xyz[3 * i + 2];
    if (x < x0) x0 = x;
    if (x > x1) x1 = x;
    if (y < y0) y0 = y;
    if (y > y1) y1 = y;
    if (z < z0) z0 = z;
  }
  let c = spacing;
  // Columns coarser than the voxels only where 2^26 columns would not do (slices stay `spacing` thick).
  while ((Math.floor((x1 - x0) / c) + 1) * (Math.floor((y1 - y0) / c) + 1) > 1 << 26) c *= 2;
  const nx = Math.floor((x1 - x0) / c) + 1, cells = nx * (Math.floor((y1 - y0) / c) + 1);
  const start = new Int32Array(cells + 1), key = new Int32Array(n);
  for (let i = 0; i < n; i++) {
    const k = Math.floor((xyz[3 * i] - x0) / c) + nx * Math.floor((xyz[3 * i + 1] - y0) / c);
    key[i] = k;
    start[k + 1]++;
  }
  for (let k = 0; k < cells; k++) start[k + 1] += start[k];
  const fill = start.slice(0, cells), order = new Int32Array(n);
  for (let i = 0; i < n; i++) order[fill[key[i]]++] = i;
  const coreOf = new Int32Array(n), cores: number[] = [];
  let slot = new Int32Array(64);
  for (let k = 0; k < cells; k++) {
    const a = start[k], b = start[k + 1];
    if (a === b) continue;
    let lo = Infinity, hi = -Infinity;
    for (let s = a; s < b; s++) { const v = Math.floor((xyz[3 * order[s] + 2] - z0) / spacing); if (v < lo) lo = v; if (v > hi) hi = v; }
    if (hi - lo + 1 > slot.length) slot = new Int32Array(hi - lo + 1);
    slot.fill(-1, 0, hi - lo + 1);
    // Stable order: the first point of a slice met is its lowest index.
    for (let s = a; s < b; s++) {
      const p = order[s], v = Math.floor((xyz[3 * p + 2] - z0) / spacing) - lo;
      if (slot[v] < 0) { slot[v] = cores.length; cores.push(p); }
      coreOf[p] = slot[v];
    }
  }
  return { cores: Int32Array.from(cores), coreOf };
}

export interface TileOptions {
  cylinderRadius: number;
  halfLength: number;
  normalRadius: number;
  statistic: 'mean' | 'median';
  minPointsForStats: number;
}

export interface TileTask {
  /** Epoch-1 points of the tile and its halo (interleaved xyz). */
  epoch1: Float64Array;
  epoch2: Float64Array;
  /** Core points (interleaved xyz). Absent: the first `nCore` points of epoch1 (every point is a core). */
  cores?: Float64Array;
  nCore: number;
  options: TileOptions;
}

export interface TileResult {
  distance: Float64Array;
  /** LoD95 without registration error (1.96·√(σ1²/n1 + σ2²/n2)); NaN with too few points. */
  lod95: Float64Array;
  n1: Uint32Array;
  n2: Uint32Array;
}

/** M3C2 of one tile's cores, without registration error (added once every tile is done). */
export function m3c2Tile(t: TileTask): TileResult {
  const cores = t.cores ?? t.epoch1;
  const r = m3c2(t.epoch1, t.epoch2, cores.subarray(0, 3 * t.nCore), { ...t.options, registrationError: 0 });
  return { distance: r.distance, lod95: r.lod95, n1: r.n1, n2: r.n2 };
}

/** Nearest `reference` point of each `query` point (both interleaved xyz): local index and squared distance. */
export function c2cTile(t: { reference: Float64Array; query: Float64Array }): { nearest: Int32Array; distance2: Float64Array } {
  const g = buildGrid(t.reference);
  const m = Math.floor(t.query.length / 3);
  const near = new Int32Array(m), dist2 = new Float64Array(m), d2 = new Float64Array(1);
  for (let i = 0; i < m; i++) {
    near[i] = nearest(g, t.query[3 * i], t.query[3 * i + 1], t.query[3 * i + 2], d2);
    dist2[i] = d2[0];
  }
  return { nearest: near, distance2: dist2 };
}
