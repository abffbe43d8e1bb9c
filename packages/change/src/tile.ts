/**
 * Change detection over XY tiles, so that it runs on several threads with results that do not depend on
 * their number: the tile layout follows from the data alone, each core point is computed in exactly one
 * tile, and a tile holds every point of both epochs its cores can reach (the halo), in a fixed order.
 */
import { buildGrid, nearest } from './grid.ts';
import { m3c2 } from './m3c2.ts';

/**
 * Interleaved xyz binned into XY tiles, and each tile into blocks (stable: stream order within a block).
 * Blocks make a halo cheap: gathering one reads only the neighbours' blocks near the tile, and tests single
 * points only in blocks the halo's edge cuts (a tile-only binning tested every point of 8 tiles per gather,
 * as long as the M3C2 computation of the tile itself).
 */
export class TiledCloud {
  /** Point indices block by block, tile by tile; tile t holds order[start[t]..start[t+1]). */
  readonly order: Int32Array;
  readonly start: Int32Array;
  /** Blocks per tile along x and y; block b of tile t holds order[blockStart[t·kx·ky + b]..]. */
  readonly kx: number;
  readonly ky: number;
  readonly blockStart: Int32Array;

  /**
   * `blockSide`: about the side of a block (default: one block per tile); a fraction of the halo suits.
   * The index arrays live in shared memory, so that kernel workers gather tiles themselves (`share`).
   */
  constructor(readonly xyz: Float64Array, readonly layout: TileLayout, blockSide = Infinity, from?: SharedTiles) {
    if (from) {
      ({ kx: this.kx, ky: this.ky, order: this.order, blockStart: this.blockStart, start: this.start } = from);
      return;
    }
    const n = Math.floor(xyz.length / 3);
    const tiles = layout.nx * layout.ny;
    this.kx = Math.max(1, Math.min(64, Math.floor(layout.w / blockSide)));
    this.ky = Math.max(1, Math.min(64, Math.floor(layout.h / blockSide)));
    const kb = this.kx * this.ky, blocks = tiles * kb;
    const key = new Int32Array(n);
    const bs = sharedInt32(blocks + 1);
    for (let i = 0; i < n; i++) {
      const k = this.blockOf(xyz[3 * i], xyz[3 * i + 1]);
      key[i] = k;
      bs[k + 1]++;
    }
    for (let k = 0; k < blocks; k++) bs[k + 1] += bs[k];
    const fill = bs.slice(0, blocks);
    this.order = sharedInt32(n);
    for (let i = 0; i < n; i++) this.order[fill[key[i]]++] = i;
    this.blockStart = bs;
    this.start = sharedInt32(tiles + 1);
    for (let t = 0; t <= tiles; t++) this.start[t] = bs[t * kb];
  }

  /**
   * What a worker needs to gather this cloud's tiles (posted, nothing is copied when `xyz` is in shared
   * memory too, as the change nodes collect it).
   */
  share(): SharedTiles {
    const { x0, y0, nx, ny, w, h } = this.layout;
    return { xyz: this.xyz, layout: { x0, y0, nx, ny, w, h }, kx: this.kx, ky: this.ky, order: this.order, blockStart: this.blockStart, start: this.start };
  }

  /** The index of `xyz` over `layout` (built on a worker: `share()` of the result goes back without a copy). */
  static index(xyz: Float64Array, layout: SharedTiles['layout'], blockSide: number): SharedTiles {
    return new TiledCloud(xyz, TileLayout.of(layout), blockSide).share();
  }

  /** The cloud `share` described, on the other side. */
  static fromShared(s: SharedTiles): TiledCloud {
    return new TiledCloud(s.xyz, TileLayout.of(s.layout), Infinity, s);
  }

  /** Block key of a point: its tile's blocks, then the block within the tile (points outside go to the border). */
  private blockOf(x: number, y: number): number {
    const L = this.layout;
    const fx = Math.min(L.nx * this.kx - 1, Math.max(0, Math.floor(((x - L.x0) / L.w) * this.kx)));
    const fy = Math.min(L.ny * this.ky - 1, Math.max(0, Math.floor(((y - L.y0) / L.h) * this.ky)));
    const ti = Math.floor(fx / this.kx), tj = Math.floor(fy / this.ky);
    return (ti + L.nx * tj) * this.kx * this.ky + (fx - ti * this.kx) + this.kx * (fy - tj * this.ky);
  }

  /** Indices of tile t's own points. */
  own(t: number): Int32Array {
    return this.order.subarray(this.start[t], this.start[t + 1]);
  }

  /**
   * Calls f(block, inside) for every block of the tiles around t that the halo box of t (its rectangle grown
   * by `halo`) touches, in a fixed order; `inside`: the block lies wholly in the box. Returns the box.
   */
  private haloBlocks(t: number, halo: number, f: (b: number, inside: boolean) => void): [number, number, number, number] {
    const L = this.layout, kx = this.kx, ky = this.ky;
    const [x0, y0, x1, y1] = L.rect(t);
    const ex0 = x0 - halo, ey0 = y0 - halo, ex1 = x1 + halo, ey1 = y1 + halo;
    const ti = t % L.nx, tj = (t - ti) / L.nx;
    const di = Math.ceil(halo / L.w), dj = Math.ceil(halo / L.h);
    const bw = L.w / kx, bh = L.h / ky, fnx = L.nx * kx, fny = L.ny * ky;
    // Blocks (in units of the whole layout) the halo box touches.
    const fx0 = Math.max(0, Math.floor((ex0 - L.x0) / bw)), fx1 = Math.min(fnx - 1, Math.floor((ex1 - L.x0) / bw));
    const fy0 = Math.max(0, Math.floor((ey0 - L.y0) / bh)), fy1 = Math.min(fny - 1, Math.floor((ey1 - L.y0) / bh));
    for (let j = Math.max(0, tj - dj); j <= Math.min(L.ny - 1, tj + dj); j++) {
      for (let i = Math.max(0, ti - di); i <= Math.min(L.nx - 1, ti + di); i++) {
        const u = i + L.nx * j;
        if (u === t) continue;
        for (let fy = Math.max(fy0, j * ky); fy <= Math.min(fy1, j * ky + ky - 1); fy++) {
          // A block on the layout's edge also holds the points beyond it: never wholly inside.
          const by0 = fy === 0 ? -Infinity : L.y0 + fy * bh, by1 = fy === fny - 1 ? Infinity : L.y0 + (fy + 1) * bh;
          for (let fx = Math.max(fx0, i * kx); fx <= Math.min(fx1, i * kx + kx - 1); fx++) {
            const bx0 = fx === 0 ? -Infinity : L.x0 + fx * bw, bx1 = fx === fnx - 1 ? Infinity : L.x0 + (fx + 1) * bw;
            f(u * kx * ky + (fx - i * kx) + kx * (fy - j * ky), bx0 >= ex0 && bx1 <= ex1 && by0 >= ey0 && by1 <= ey1);
          }
        }
      }
    }
    return [ex0, ey0, ex1, ey1];
  }

  /** Indices of tile t's points, then of every other point within `halo` (XY, box) of its rectangle. */
  private haloIndices(t: number, halo: number, visit: (p: number) => void): void {
    const own = this.own(t), order = this.order, bs = this.blockStart, xyz = this.xyz;
    for (let k = 0; k < own.length; k++) visit(own[k]);
    const pending: number[] = [];
    const [ex0, ey0, ex1, ey1] = this.haloBlocks(t, halo, (b, inside) => { pending.push(b, inside ? 1 : 0); });
    for (let q = 0; q < pending.length; q += 2) {
      const b = pending[q], inside = pending[q + 1] === 1;
      for (let s = bs[b], e = bs[b + 1]; s < e; s++) {
        const p = order[s];
        if (inside) { visit(p); continue; }
        const x = xyz[3 * p], y = xyz[3 * p + 1];
        if (x >= ex0 && x <= ex1 && y >= ey0 && y <= ey1) visit(p);
      }
    }
  }

  /** An upper bound of the points `gatherInto(t, halo)` writes: tile t's and those of every block it reads. */
  haloCapacity(t: number, halo: number): number {
    let cap = this.start[t + 1] - this.start[t];
    this.haloBlocks(t, halo, (b) => { cap += this.blockStart[b + 1] - this.blockStart[b]; });
    return cap;
  }

  /**
   * `gather(t, halo).xyz` written straight into `out` (of at least 3 × `haloCapacity` values, e.g. a kernel's
   * memory: no array in between); returns the number of points.
   */
  gatherInto(t: number, halo: number, out: Float64Array): number {
    const xyz = this.xyz;
    let m = 0;
    this.haloIndices(t, halo, (p) => { out[3 * m] = xyz[3 * p]; out[3 * m + 1] = xyz[3 * p + 1]; out[3 * m + 2] = xyz[3 * p + 2]; m++; });
    return m;
  }

  /**
   * Tile t's points, then every other point within `halo` (XY, box) of its rectangle, block by block:
   * interleaved xyz and their indices.
   */
  gather(t: number, halo: number): { xyz: Float64Array; idx: Int32Array; own: number } {
    const idx = new Int32Array(this.haloCapacity(t, halo));
    let m = 0;
    this.haloIndices(t, halo, (p) => { idx[m++] = p; });
    const out = new Float64Array(3 * m), xyz = this.xyz;
    for (let k = 0; k < m; k++) {
      const p = idx[k];
      out[3 * k] = xyz[3 * p]; out[3 * k + 1] = xyz[3 * p + 1]; out[3 * k + 2] = xyz[3 * p + 2];
    }
    return { xyz: out, idx: idx.slice(0, m), own: this.start[t + 1] - this.start[t] };
  }
}

/** An Int32Array in shared memory (workers read it without a copy). */
function sharedInt32(n: number): Int32Array {
  return new Int32Array(new SharedArrayBuffer(4 * Math.max(1, n)), 0, n);
}

/** A TiledCloud as posted to a worker (`TiledCloud.share`). */
export interface SharedTiles {
  xyz: Float64Array;
  layout: Pick<TileLayout, 'x0' | 'y0' | 'nx' | 'ny' | 'w' | 'h'>;
  kx: number;
  ky: number;
  order: Int32Array;
  blockStart: Int32Array;
  start: Int32Array;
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

  /** A layout from its fields (as posted to a worker). */
  static of(f: Pick<TileLayout, 'x0' | 'y0' | 'nx' | 'ny' | 'w' | 'h'>): TileLayout {
    return Object.assign(Object.create(TileLayout.prototype) as TileLayout, f);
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

/** A tile of two shared clouds (`TiledCloud.share`), gathered by the worker that computes it. */
export interface SharedTileTask {
  epoch1: SharedTiles;
  epoch2: SharedTiles;
  tile: number;
  halo: number;
  /** Core points (interleaved xyz). Absent: the points of the tile in epoch 1 (every point is a core). */
  cores?: Float64Array;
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
