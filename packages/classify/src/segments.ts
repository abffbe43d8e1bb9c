/**
 * Order-independent segmentation helpers: a union-find whose roots are the smallest member index, and an
 * XY grid over points for fixed-radius neighbour queries. The components of a graph do not depend on the
 * order its edges are added in, and a root that is always the smallest index names each component the same
 * way whatever that order was: so segments (and their ids) are the same for any tiling or thread count, as
 * long as the edge predicate is a symmetric function of the two points' own (exact) data.
 */

/** Disjoint sets over 0..n-1; `find` returns the smallest index of the set. */
export class UnionFind {
  readonly parent: Int32Array;
  constructor(n: number) {
    this.parent = new Int32Array(n);
    for (let i = 0; i < n; i++) this.parent[i] = i;
  }
  find(i: number): number {
    const p = this.parent;
    while (p[i] !== i) {
      // Path halving keeps the trees flat without recursion.
      p[i] = p[p[i]];
      i = p[i];
    }
    return i;
  }
  union(a: number, b: number): void {
    const ra = this.find(a), rb = this.find(b);
    if (ra === rb) return;
    // The smaller index becomes the root: the root is the set's minimum whatever the order of unions.
    if (ra < rb) this.parent[rb] = ra;
    else this.parent[ra] = rb;
  }
  /** Root of every element (after all unions). */
  roots(): Int32Array {
    const n = this.parent.length, r = new Int32Array(n);
    for (let i = 0; i < n; i++) r[i] = this.find(i);
    return r;
  }
}

/**
 * Points binned into square XY cells (CSR layout), for "every point within distance r" queries. Cells are
 * `cell` wide; a query scans as many rings of cells as its radius needs, so radii may vary per query.
 */
export class NeighbourGrid {
  private readonly x0: number;
  private readonly y0: number;
  private readonly nx: number;
  private readonly ny: number;
  private readonly start: Uint32Array;
  private readonly items: Uint32Array;

  /** `xyz` interleaved (3 per point); only the points `use(i)` accepts are binned (all when omitted). */
  constructor(readonly xyz: ArrayLike<number>, readonly cell: number, use?: (i: number) => boolean) {
    const n = Math.floor(xyz.length / 3);
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    for (let i = 0; i < n; i++) {
      if (use && !use(i)) continue;
      const x = xyz[3 * i], y = xyz[3 * i + 1];
      if (x < x0) x0 = x;
      if (x > x1) x1 = x;
      if (y < y0) y0 = y;
      if (y > y1) y1 = y;
    }
    if (!(x1 >= x0)) { x0 = y0 = 0; x1 = y1 = 0; }
    if (!(cell > 0)) throw new Error(`grid cell must be positive, got ${cell}`);
    // Bounded cell count: widen the cells of a huge sparse extent rather than allocate billions of them.
    let c = cell;
    while (((x1 - x0) / c + 1) * ((y1 - y0) / c + 1) > Math.max(1 << 16, 4 * n)) c *= 1.5;
    this.cell = c;
    this.x0 = x0; this.y0 = y0;
    this.nx = Math.floor((x1 - x0) / c) + 1;
    this.ny = Math.floor((y1 - y0) / c) + 1;
    const cellOf = new Int32Array(n).fill(-1);
    const start = new Uint32Array(this.nx * this.ny + 1);
    for (let i = 0; i < n; i++) {
      if (use && !use(i)) continue;
      const k = this.cellIndex(xyz[3 * i], xyz[3 * i + 1]);
      cellOf[i] = k;
      start[k + 1]++;
    }
    for (let k = 0; k < this.nx * this.ny; k++) start[k + 1] += start[k];
    const fill = start.slice(0, this.nx * this.ny);
    const items = new Uint32Array(start[this.nx * this.ny]);
    // Ascending point index within a cell: queries visit neighbours in a fixed order.
    for (let i = 0; i < n; i++) if (cellOf[i] >= 0) items[fill[cellOf[i]]++] = i;
    this.start = start;
    this.items = items;
  }

  private cellIndex(x: number, y: number): number {
    const cx = Math.min(this.nx - 1, Math.max(0, Math.floor((x - this.x0) / this.cell)));
    const cy = Math.min(this.ny - 1, Math.max(0, Math.floor((y - this.y0) / this.cell)));
    return cy * this.nx + cx;
  }

  /**
   * Calls `visit(j, d2)` for every binned point j ≠ i within 3D distance r of point i (d2: squared
   * distance), or within XY distance r when `xyOnly`.
   */
  forEachWithin(i: number, r: number, visit: (j: number, d2: number) => void, xyOnly = false): void {
    const p = this.xyz;
    const x = p[3 * i], y = p[3 * i + 1], z = p[3 * i + 2];
    const r2 = r * r;
    const cx0 = Math.max(0, Math.floor((x - r - this.x0) / this.cell)), cx1 = Math.min(this.nx - 1, Math.floor((x + r - this.x0) / this.cell));
    const cy0 = Math.max(0, Math.floor((y - r - this.y0) / this.cell)), cy1 = Math.min(this.ny - 1, Math.floor((y + r - this.y0) / this.cell));
    const { start, items } = this;
    for (let cy = cy0; cy <= cy1; cy++) {
      for (let k = cy * this.nx + cx0, e = cy * this.nx + cx1; k <= e; k++) {
        for (let t = start[k], te = start[k + 1]; t < te; t++) {
          const j = items[t];
          if (j === i) continue;
          const dx = p[3 * j] - x, dy = p[3 * j + 1] - y;
          let d2 = dx * dx + dy * dy;
          if (!xyOnly) { const dz = p[3 * j + 2] - z; d2 += dz * dz; }
          if (d2 <= r2) visit(j, d2);
        }
      }
    }
  }
}
