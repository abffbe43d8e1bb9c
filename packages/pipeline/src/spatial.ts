/**
 * Neighbourhood operations on streams in arbitrary point order. Points are binned into an XY grid of
 * tiles over the stream bounds; each tile goes to a kernel worker with a halo of the points around it.
 * For k-nearest-neighbour operations the halo width is a guess, so every result is checked: a point is
 * exact when its k-th neighbour is closer than the edge of the region the worker saw (ignoring edges on
 * the border of the data). Unsure points are recomputed once with every point within their k-th distance,
 * which bounds the true one. So results never depend on tiles, package sizes or thread counts.
 */
import type { KernelArgs, KernelResult, KernelTask } from './kernel-ops.ts';
import type { NodeIO, PointPackage, StreamInfo, Vec3 } from './types.ts';

export interface Tile {
  rect: [number, number, number, number];
  xyz: Float32Array;
  /** Stream index of each point. */
  idx: Uint32Array;
  /**
   * The points are ordered by SUB×SUB sub-cells of the tile (stream order within one): sub-cell c holds
   * points [cellStart[c], cellStart[c + 1]). Halo gathering then reads only the sub-cells near an edge.
   */
  cellStart: Uint32Array;
  /** Per sub-cell z min and max (2 per cell; +Inf/-Inf when empty), made on first use by `gatherBalls`. */
  zRange?: Float32Array;
}

const SUB = 16;

/** Reorders a tile's points by sub-cell (a stable counting sort). */
function subdivide(rect: Tile['rect'], xyz: Float32Array, idx: Uint32Array): Tile {
  const n = idx.length;
  const [x0, y0, x1, y1] = rect;
  const sx = SUB / Math.max(x1 - x0, 1e-12), sy = SUB / Math.max(y1 - y0, 1e-12);
  const cell = new Uint16Array(n);
  const cellStart = new Uint32Array(SUB * SUB + 1);
  for (let i = 0; i < n; i++) {
    const cx = Math.min(SUB - 1, Math.max(0, Math.floor((xyz[3 * i] - x0) * sx)));
    const cy = Math.min(SUB - 1, Math.max(0, Math.floor((xyz[3 * i + 1] - y0) * sy)));
    const c = cy * SUB + cx;
    cell[i] = c;
    cellStart[c + 1]++;
  }
  for (let c = 0; c < SUB * SUB; c++) cellStart[c + 1] += cellStart[c];
  const fill = cellStart.slice(0, SUB * SUB);
  const oxyz = new Float32Array(3 * n), oidx = new Uint32Array(n);
  for (let i = 0; i < n; i++) {
    const o = fill[cell[i]]++;
    oxyz[3 * o] = xyz[3 * i]; oxyz[3 * o + 1] = xyz[3 * i + 1]; oxyz[3 * o + 2] = xyz[3 * i + 2];
    oidx[o] = idx[i];
  }
  return { rect, xyz: oxyz, idx: oidx, cellStart };
}

/** The default local origin for float32 kernel coordinates: the rounded centre of the bounds. */
export function defaultOrigin(info: StreamInfo): Vec3 {
  return [0, 1, 2].map((a) => Math.round((info.min[a] + info.max[a]) / 2)) as Vec3;
}

/** Interleaved float32 xyz of a package relative to `origin` (computed in double, rounded once to float). */
export function localXyz(pkg: PointPackage, info: StreamInfo, origin: Vec3): Float32Array {
  const out = new Float32Array(pkg.count * 3);
  const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
  const [gx, gy, gz] = origin;
  const { X, Y, Z } = pkg;
  // World coordinate first, then minus the origin: what a user handing the same points to PCL computes.
  for (let i = 0, j = 0; i < pkg.count; i++, j += 3) {
    out[j] = X[i] * sx + ox - gx;
    out[j + 1] = Y[i] * sy + oy - gy;
    out[j + 2] = Z[i] * sz + oz - gz;
  }
  return out;
}

class Growable {
  private parts: Float32Array[] = [];
  private iparts: Uint32Array[] = [];
  private cur = new Float32Array(3 * 4096);
  private icur = new Uint32Array(4096);
  private n = 0;
  count = 0;
  push(x: number, y: number, z: number, i: number): void {
    if (this.n === this.icur.length) {
      this.parts.push(this.cur);
      this.iparts.push(this.icur);
      const size = Math.min(1 << 20, this.icur.length * 2);
      this.cur = new Float32Array(3 * size);
      this.icur = new Uint32Array(size);
      this.n = 0;
    }
    const j = 3 * this.n;
    this.cur[j] = x; this.cur[j + 1] = y; this.cur[j + 2] = z;
    this.icur[this.n++] = i;
    this.count++;
  }
  take(): { xyz: Float32Array; idx: Uint32Array } {
    const xyz = new Float32Array(3 * this.count), idx = new Uint32Array(this.count);
    let o = 0;
    for (let p = 0; p < this.parts.length; p++) { xyz.set(this.parts[p], 3 * o); idx.set(this.iparts[p], o); o += this.iparts[p].length; }
    xyz.set(this.cur.subarray(0, 3 * this.n), 3 * o);
    idx.set(this.icur.subarray(0, this.n), o);
    this.parts = []; this.iparts = [];
    return { xyz, idx };
  }
}

export class TileGrid {
  readonly nx: number;
  readonly ny: number;
  readonly x0: number;
  readonly y0: number;
  readonly w: number;
  readonly h: number;
  private bins: Growable[];
  private tiles: Tile[] | null = null;
  /** Extent of the data actually seen (local coordinates). */
  readonly seen = [Infinity, Infinity, -Infinity, -Infinity];

  constructor(info: StreamInfo, readonly origin: Vec3, targetPerTile: number) {
    this.x0 = info.min[0] - origin[0];
    this.y0 = info.min[1] - origin[1];
    const wx = Math.max(info.max[0] - info.min[0], 1e-9), wy = Math.max(info.max[1] - info.min[1], 1e-9);
    const cells = Math.max(1, Math.ceil(info.pointCount / Math.max(1, targetPerTile)));
    this.nx = Math.max(1, Math.min(1024, Math.round(Math.sqrt((cells * wx) / wy))));
    this.ny = Math.max(1, Math.min(1024, Math.ceil(cells / this.nx)));
    this.w = wx / this.nx;
    this.h = wy / this.ny;
    this.bins = Array.from({ length: this.nx * this.ny }, () => new Growable());
  }

  add(xyz: Float32Array, start: number): void {
    const { nx, ny, x0, y0, w, h, seen } = this;
    for (let i = 0, j = 0; j < xyz.length; i++, j += 3) {
      const x = xyz[j], y = xyz[j + 1];
      const cx = Math.min(nx - 1, Math.max(0, Math.floor((x - x0) / w)));
      const cy = Math.min(ny - 1, Math.max(0, Math.floor((y - y0) / h)));
      if (x < seen[0]) seen[0] = x;
      if (y < seen[1]) seen[1] = y;
      if (x > seen[2]) seen[2] = x;
      if (y > seen[3]) seen[3] = y;
      this.bins[cy * nx + cx].push(x, y, xyz[j + 2], start + i);
    }
  }

  /** The non-empty tiles (call once all points are added). */
  finish(): Tile[] {
    if (this.tiles) return this.tiles;
    const out: Tile[] = [];
    this.bins.forEach((b, c) => {
      if (!b.count) return;
      const cx = c % this.nx, cy = Math.floor(c / this.nx);
      const { xyz, idx } = b.take();
      out.push(subdivide([this.x0 + cx * this.w, this.y0 + cy * this.h, this.x0 + (cx + 1) * this.w, this.y0 + (cy + 1) * this.h], xyz, idx));
    });
    this.bins = [];
    this.tiles = out;
    return out;
  }

  /**
   * Kernel input for `core` (indices into tile.xyz; all when omitted): the core points first, then the
   * tile's other points, then every point of other tiles within `margin` (XY) of the tile.
   */
  gather(tile: Tile, margin: number, core?: Uint32Array): { xyz: Float32Array; nCore: number; coreIdx: Uint32Array; coreLocal: Uint32Array } {
    const tiles = this.finish();
    const [rx0, ry0, rx1, ry1] = tile.rect;
    const ex0 = rx0 - margin, ey0 = ry0 - margin, ex1 = rx1 + margin, ey1 = ry1 + margin;
    const n = tile.idx.length;
    const coreLocal = core ?? identity(n);
    let haloCount = 0;
    const others: { t: Tile; sel: Uint32Array }[] = [];
    for (const t of tiles) {
      if (t === tile) continue;
      const [a, b, c, d] = t.rect;
      if (a > ex1 || c < ex0 || b > ey1 || d < ey0) continue;
      const sel: number[] = [];
      const p = t.xyz;
      // Only the sub-cells of t that meet the expanded rectangle.
      const sw = (c - a) / SUB, sh = (d - b) / SUB;
      const cx0 = Math.max(0, Math.floor((ex0 - a) / sw)), cx1 = Math.min(SUB - 1, Math.floor((ex1 - a) / sw));
      const cy0 = Math.max(0, Math.floor((ey0 - b) / sh)), cy1 = Math.min(SUB - 1, Math.floor((ey1 - b) / sh));
      for (let cy = cy0; cy <= cy1; cy++) {
        for (let i = t.cellStart[cy * SUB + cx0], e = t.cellStart[cy * SUB + cx1 + 1]; i < e; i++) {
          const x = p[3 * i], y = p[3 * i + 1];
          if (x >= ex0 && x <= ex1 && y >= ey0 && y <= ey1) sel.push(i);
        }
      }
      if (sel.length) { others.push({ t, sel: Uint32Array.from(sel) }); haloCount += sel.length; }
    }
    const restCount = n - coreLocal.length;
    const xyz = new Float32Array(3 * (n + haloCount));
    const src = tile.xyz;
    let o = 0;
    const copy = (from: Float32Array, i: number) => { xyz[o++] = from[3 * i]; xyz[o++] = from[3 * i + 1]; xyz[o++] = from[3 * i + 2]; };
    for (const i of coreLocal) copy(src, i);
    if (restCount > 0) {
      const isCore = new Uint8Array(n);
      for (const i of coreLocal) isCore[i] = 1;
      for (let i = 0; i < n; i++) if (!isCore[i]) copy(src, i);
    }
    for (const { t, sel } of others) for (const i of sel) copy(t.xyz, i);
    const coreIdx = new Uint32Array(coreLocal.length);
    for (let i = 0; i < coreLocal.length; i++) coreIdx[i] = tile.idx[coreLocal[i]];
    return { xyz, nCore: coreLocal.length, coreIdx, coreLocal };
  }

  /**
   * Kernel input to recompute `core` (indices into tile.xyz) exactly when each core point's k nearest
   * neighbours are known to lie within `radius` of it (3-D; its k-th distance in a first pass over fewer
   * points): the core points first, then every other point, of any tile, within the radius of one of them.
   * A far outlier (noise high above the ground) has a large radius, but its ball reaches few points, and
   * sub-cells whose box (their z range included) lies outside it are skipped unread; a halo of the whole
   * radius around the tile would read and index the points of a large part of the cloud instead.
   */
  gatherBalls(tile: Tile, core: Uint32Array, radius: Float32Array): { xyz: Float32Array; nCore: number; coreIdx: Uint32Array } {
    const tiles = this.finish();
    const taken = new Map<Tile, Uint8Array>();
    const takenOf = (t: Tile) => { let m = taken.get(t); if (!m) { m = new Uint8Array(t.idx.length); taken.set(t, m); } return m; };
    const own = takenOf(tile);
    for (const i of core) own[i] = 1;
    const halo: number[] = [];
    const src = tile.xyz;
    for (let k = 0; k < core.length; k++) {
      const x = src[3 * core[k]], y = src[3 * core[k] + 1], z = src[3 * core[k] + 2];
      // Float32 distances of the kernel against float64 ones here: a hair wider, never narrower.
      const r = radius[k] * 1.0001 + 1e-6, r2 = r * r;
      for (const t of tiles) {
        const [a, b, c, d] = t.rect;
        if (a > x + r || c < x - r || b > y + r || d < y - r) continue;
        const zr = zRangeOf(t), p = t.xyz, mark = takenOf(t);
        const sw = (c - a) / SUB, sh = (d - b) / SUB;
        const cx0 = Math.max(0, Math.floor((x - r - a) / sw)), cx1 = Math.min(SUB - 1, Math.floor((x + r - a) / sw));
        const cy0 = Math.max(0, Math.floor((y - r - b) / sh)), cy1 = Math.min(SUB - 1, Math.floor((y + r - b) / sh));
        for (let cy = cy0; cy <= cy1; cy++) {
          for (let cx = cx0; cx <= cx1; cx++) {
            const cell = cy * SUB + cx;
            if (t.cellStart[cell] === t.cellStart[cell + 1]) continue;
            const gx = Math.max(0, a + cx * sw - x, x - (a + (cx + 1) * sw));
            const gy = Math.max(0, b + cy * sh - y, y - (b + (cy + 1) * sh));
            const gz = Math.max(0, zr[2 * cell] - z, z - zr[2 * cell + 1]);
            if (gx * gx + gy * gy + gz * gz > r2) continue;
            for (let i = t.cellStart[cell], e = t.cellStart[cell + 1]; i < e; i++) {
              if (mark[i]) continue;
              const dx = p[3 * i] - x, dy = p[3 * i + 1] - y, dz = p[3 * i + 2] - z;
              if (dx * dx + dy * dy + dz * dz <= r2) { mark[i] = 1; halo.push(p[3 * i], p[3 * i + 1], p[3 * i + 2]); }
            }
          }
        }
      }
    }
    const xyz = new Float32Array(3 * core.length + halo.length);
    for (let k = 0; k < core.length; k++) xyz.set(src.subarray(3 * core[k], 3 * core[k] + 3), 3 * k);
    xyz.set(halo, 3 * core.length);
    const coreIdx = Uint32Array.from(core, (i) => tile.idx[i]);
    return { xyz, nCore: core.length, coreIdx };
  }

  /**
   * Indices (into `coreLocal`) of the core points whose k-th neighbour distance is not safely inside the
   * region gathered with `margin`.
   */
  unsure(tile: Tile, margin: number, coreLocal: Uint32Array, kth: Float32Array): Uint32Array {
    const [rx0, ry0, rx1, ry1] = tile.rect;
    const s = this.seen;
    // A side of the region on or beyond the data's extent hides no points.
    const lx = rx0 - margin <= s[0] ? Infinity : rx0 - margin, ly = ry0 - margin <= s[1] ? Infinity : ry0 - margin;
    const hx = rx1 + margin >= s[2] ? Infinity : rx1 + margin, hy = ry1 + margin >= s[3] ? Infinity : ry1 + margin;
    const out: number[] = [];
    const p = tile.xyz;
    for (let i = 0; i < coreLocal.length; i++) {
      const j = 3 * coreLocal[i];
      const x = p[j], y = p[j + 1];
      const bound = Math.min(lx === Infinity ? Infinity : x - lx, hx === Infinity ? Infinity : hx - x, ly === Infinity ? Infinity : y - ly, hy === Infinity ? Infinity : hy - y);
      if (!(kth[i] < bound)) out.push(i);
    }
    return Uint32Array.from(out);
  }
}

/** A tile's per-sub-cell z ranges (made once). */
function zRangeOf(t: Tile): Float32Array {
  if (t.zRange) return t.zRange;
  const zr = new Float32Array(2 * SUB * SUB);
  for (let c = 0; c < SUB * SUB; c++) {
    let lo = Infinity, hi = -Infinity;
    for (let i = t.cellStart[c], e = t.cellStart[c + 1]; i < e; i++) { const z = t.xyz[3 * i + 2]; if (z < lo) lo = z; if (z > hi) hi = z; }
    zr[2 * c] = lo; zr[2 * c + 1] = hi;
  }
  return (t.zRange = zr);
}

function identity(n: number): Uint32Array {
  const a = new Uint32Array(n);
  for (let i = 0; i < n; i++) a[i] = i;
  return a;
}

/** Rough k-NN radius from the XY density (a first guess for the halo; results are checked anyway). */
export function guessKnnRadius(info: StreamInfo, k: number): number {
  const area = Math.max(1e-12, (info.max[0] - info.min[0]) * (info.max[1] - info.min[1]));
  return Math.sqrt((k * area) / (Math.PI * Math.max(1, info.pointCount)));
}

/** Kernel operations over a neighbourhood: core points plus a halo (see kernel-ops.ts). */
export type NeighbourhoodOp = 'knnMean' | 'normals' | 'eigenScales' | 'radiusCount';

export interface NeighbourhoodSpec<O extends NeighbourhoodOp = NeighbourhoodOp> {
  /** Kernel operation and its arguments besides xyz/nCore. */
  op: O;
  args: Omit<KernelArgs<O>, 'xyz' | 'nCore'>;
  /** Fixed-radius operations: the exact halo; k-NN operations: undefined (checked with `kth`). */
  fixedMargin?: number;
  /** First halo guess for k-NN operations. */
  margin?: number;
  /** Receives the results for the core points (`coreIdx` = stream indices). */
  onResult(coreIdx: Uint32Array, result: KernelResult<O>): void;
}

/** One call of a neighbourhood operation on xyz whose first nCore points are the core. */
function neighbourhoodTask<O extends NeighbourhoodOp>(spec: NeighbourhoodSpec<O>, xyz: Float32Array, nCore: number): KernelTask<O> {
  // TypeScript does not see that Omit<args, 'xyz' | 'nCore'> plus xyz and nCore is the operation's args.
  return { op: spec.op, args: { ...spec.args, xyz, nCore } as KernelArgs<O>, transfer: [xyz.buffer as ArrayBuffer] };
}

/** k-th neighbour distances of a k-NN result (what tells whether the halo was wide enough). */
const kthOf = (r: KernelResult<NeighbourhoodOp>): Float32Array => (r as { kth?: Float32Array }).kth ?? new Float32Array(0);

/** Run a neighbourhood kernel over every tile on the node's kernel workers; returns statistics. */
export async function runNeighbourhood<O extends NeighbourhoodOp>(io: NodeIO, grid: TileGrid, spec: NeighbourhoodSpec<O>): Promise<{ tiles: number; retried: number }> {
  // Largest first: the last tasks are small, so the workers finish together.
  const tiles = [...grid.finish()].sort((a, b) => b.idx.length - a.idx.length);
  const total = tiles.reduce((a, t) => a + t.idx.length, 0);
  let margin = spec.fixedMargin ?? spec.margin ?? 0;
  if (spec.fixedMargin === undefined && tiles.length > 1) margin = Math.max(margin, await pilotMargin(io, grid, tiles, spec));
  let done = 0, retried = 0, next = 0;
  const call = (xyz: Float32Array, nCore: number) => io.kernels.run(neighbourhoodTask(spec, xyz, nCore));
  const lane = async () => {
    while (next < tiles.length) {
      await io.checkpoint();
      // Another lane may have taken the last tile while this one waited at the checkpoint.
      if (next >= tiles.length) break;
      const tile = tiles[next++];
      const m = margin;
      const g = grid.gather(tile, m);
      const r = await call(g.xyz, g.nCore);
      if (spec.fixedMargin === undefined) {
        const kth = kthOf(r);
        const bad = grid.unsure(tile, m, g.coreLocal, kth);
        // Good points are final; report them, then redo the unsure ones with a wide enough halo.
        if (bad.length < g.nCore) spec.onResult(g.coreIdx, r);
        if (bad.length) {
          retried += bad.length;
          let wide = 0;
          for (const i of bad) wide = Math.max(wide, kth[i]);
          // Later tiles start with a halo that would have made most of these points sure.
          if (bad.length > 0.02 * g.nCore) margin = Math.max(margin, percentile(kth, 0.99));
          const coreLocal = Uint32Array.from(bad, (i) => g.coreLocal[i]);
          // Each unsure point's k-th distance bounds the true one: the points within it of each suffice.
          // Without one (fewer than k points seen), a halo wider than the data.
          const g2 = Number.isFinite(wide)
            ? grid.gatherBalls(tile, coreLocal, Float32Array.from(bad, (i) => kth[i]))
            : grid.gather(tile, Math.max(grid.w * grid.nx, grid.h * grid.ny) * 2, coreLocal);
          spec.onResult(g2.coreIdx, await call(g2.xyz, g2.nCore));
        }
      } else {
        spec.onResult(g.coreIdx, r);
      }
      done += tile.idx.length;
      io.report('computing', done / Math.max(1, total));
    }
  };
  await Promise.all(Array.from({ length: io.kernels.maxWorkers + 1 }, lane));
  return { tiles: tiles.length, retried };
}

/**
 * A k-NN halo from the data: the operation on every point of a small square in the middle of the fullest
 * tile (all its points, so the density is the real one), 1.25 × the 99th percentile of the k-th neighbour
 * distances of the square's inner half. A halo that is too small costs a second pass over the unsure points;
 * one too large only costs halo points. XY-density guesses fail on volumetric data (terrestrial scans, forests).
 */
async function pilotMargin<O extends NeighbourhoodOp>(io: NodeIO, grid: TileGrid, tiles: Tile[], spec: NeighbourhoodSpec<O>): Promise<number> {
  const tile = tiles.reduce((a, t) => (t.idx.length > a.idx.length ? t : a));
  const n = tile.idx.length;
  const [x0, y0, x1, y1] = tile.rect;
  const f = Math.min(1, Math.sqrt(8_000 / Math.max(1, n)));
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2, hx = ((x1 - x0) * f) / 2, hy = ((y1 - y0) * f) / 2;
  const inner: number[] = [], outer: number[] = [];
  const p = tile.xyz;
  for (let i = 0, j = 0; i < n; i++, j += 3) {
    const dx = Math.abs(p[j] - cx), dy = Math.abs(p[j + 1] - cy);
    if (dx <= hx && dy <= hy) (dx <= hx / 2 && dy <= hy / 2 ? inner : outer).push(i);
  }
  if (inner.length < 50) return 0;
  const xyz = new Float32Array(3 * (inner.length + outer.length));
  let o = 0;
  for (const list of [inner, outer]) for (const i of list) { xyz[o++] = p[3 * i]; xyz[o++] = p[3 * i + 1]; xyz[o++] = p[3 * i + 2]; }
  const r = await io.kernels.run(neighbourhoodTask(spec, xyz, inner.length));
  const q = percentile(kthOf(r), 0.99);
  return Number.isFinite(q) ? 1.25 * q : 0;
}

function percentile(a: Float32Array, q: number): number {
  const s = Float32Array.from(a.filter(Number.isFinite)).sort();
  return s.length ? s[Math.min(s.length - 1, Math.floor(q * s.length))] : 0;
}
