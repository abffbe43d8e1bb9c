/**
 * Plain TypeScript reference implementations of the wasm kernels: the oracle
 * for the tests and the baseline for bench.ts. Semantics are identical to the
 * C++ kernels (same double-precision arithmetic for grid selection, same
 * tie-breaking), so integer results must match exactly.
 */

export type Vec3Tuple = readonly [number, number, number];

/** A node's axis-aligned box (compatible with @vantage/las Bounds3). */
export interface Box3 {
  min: Vec3Tuple;
  max: Vec3Tuple;
}

export const MORTON_BITS = 21;
const MORTON_MAX = (1 << MORTON_BITS) - 1;

/** (v - min) >> shift, clamped to [0, 2^21 - 1]. */
export function mortonQuantize(v: number, min: number, shift: number): number {
  let d = v - min;
  if (d < 0) return 0;
  d = Math.floor(d / 2 ** Math.min(shift, 63));
  return d > MORTON_MAX ? MORTON_MAX : d;
}

/** SPREAD[v] puts bit i of an 11-bit v at bit 3i. */
const SPREAD = (() => {
  const t = new Uint32Array(2048);
  for (let v = 0; v < 2048; v++) {
    let s = 0;
    for (let b = 0; b < 11; b++) if (v & (1 << b)) s |= 1 << (3 * b);
    t[v] = s >>> 0;
  }
  return t;
})();

/**
 * Morton codes as (hi, lo) 32-bit halves: code bit 3i = x_i, 3i+1 = y_i,
 * 3i+2 = z_i, i < 21 (63 bits).
 */
export function mortonCodesHiLo(
  x: Int32Array,
  y: Int32Array,
  z: Int32Array,
  min: Vec3Tuple,
  shift: number,
  n = x.length,
): { hi: Uint32Array; lo: Uint32Array } {
  const hi = new Uint32Array(n);
  const lo = new Uint32Array(n);
  const [mx, my, mz] = min;
  for (let i = 0; i < n; i++) {
    const qx = mortonQuantize(x[i], mx, shift);
    const qy = mortonQuantize(y[i], my, shift);
    const qz = mortonQuantize(z[i], mz, shift);
    lo[i] = (SPREAD[qx & 0x7ff] | (SPREAD[qy & 0x7ff] << 1) | (SPREAD[qz & 0x3ff] << 2)) >>> 0;
    hi[i] = ((SPREAD[qx >>> 11] << 1) | (SPREAD[qy >>> 11] << 2) | SPREAD[qz >>> 10]) >>> 0;
  }
  return { hi, lo };
}

export function mortonCodes(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number): BigUint64Array {
  const { hi, lo } = mortonCodesHiLo(x, y, z, min, shift);
  const out = new BigUint64Array(x.length);
  const u32 = new Uint32Array(out.buffer);
  for (let i = 0; i < x.length; i++) {
    u32[2 * i] = lo[i];
    u32[2 * i + 1] = hi[i];
  }
  return out;
}

/** Obviously-correct bit-by-bit Morton code (slow; for tests). */
export function mortonCodeSlow(qx: number, qy: number, qz: number): bigint {
  let c = 0n;
  for (let b = 0; b < MORTON_BITS; b++) {
    const bit = BigInt(b * 3);
    if (qx & (1 << b)) c |= 1n << bit;
    if (qy & (1 << b)) c |= 1n << (bit + 1n);
    if (qz & (1 << b)) c |= 1n << (bit + 2n);
  }
  return c;
}

/**
 * Stable LSD radix sort of 64-bit keys given as (hi, lo) halves (sorted in
 * place); returns perm with perm[i] = original index of the i-th key.
 */
export function radixSortHiLo(hi: Uint32Array, lo: Uint32Array): Uint32Array {
  const n = hi.length;
  let perm: Uint32Array = new Uint32Array(n);
  for (let i = 0; i < n; i++) perm[i] = i;
  if (n < 2) return perm;
  // 6 digits: lo[0:11) lo[11:22) lo[22:32) hi[0:11) hi[11:22) hi[22:32)
  const digits: Array<[0 | 1, number, number]> = [
    [0, 0, 11],
    [0, 11, 11],
    [0, 22, 10],
    [1, 0, 11],
    [1, 11, 11],
    [1, 22, 10],
  ];
  let sh: Uint32Array = hi,
    sl: Uint32Array = lo,
    dh: Uint32Array = new Uint32Array(n),
    dl: Uint32Array = new Uint32Array(n),
    dp: Uint32Array = new Uint32Array(n);
  const count = new Uint32Array(2048);
  for (const [half, shift, bits] of digits) {
    const mask = (1 << bits) - 1;
    const src = half ? sh : sl;
    count.fill(0);
    for (let i = 0; i < n; i++) count[(src[i] >>> shift) & mask]++;
    if (count[(src[0] >>> shift) & mask] === n) continue;
    let sum = 0;
    for (let b = 0; b <= mask; b++) {
      const c = count[b];
      count[b] = sum;
      sum += c;
    }
    for (let i = 0; i < n; i++) {
      const o = count[(src[i] >>> shift) & mask]++;
      dh[o] = sh[i];
      dl[o] = sl[i];
      dp[o] = perm[i];
    }
    [sh, dh] = [dh, sh];
    [sl, dl] = [dl, sl];
    [perm, dp] = [dp, perm];
  }
  if (sh !== hi) {
    hi.set(sh);
    lo.set(sl);
  }
  return perm;
}

/** Stable sort of 64-bit keys: sorted copy of the keys and the permutation. */
export function sortByKeyU64(keys: BigUint64Array): { keys: BigUint64Array; perm: Uint32Array } {
  const n = keys.length;
  const u32 = new Uint32Array(keys.buffer, keys.byteOffset, n * 2);
  const hi = new Uint32Array(n);
  const lo = new Uint32Array(n);
  for (let i = 0; i < n; i++) {
    lo[i] = u32[2 * i];
    hi[i] = u32[2 * i + 1];
  }
  const perm = radixSortHiLo(hi, lo);
  const out = new BigUint64Array(n);
  const o32 = new Uint32Array(out.buffer);
  for (let i = 0; i < n; i++) {
    o32[2 * i] = lo[i];
    o32[2 * i + 1] = hi[i];
  }
  return { keys: out, perm };
}

/** Permutation that orders the points by Morton code (stable). */
export function mortonOrder(x: Int32Array, y: Int32Array, z: Int32Array, min: Vec3Tuple, shift: number): Uint32Array {
  const { hi, lo } = mortonCodesHiLo(x, y, z, min, shift);
  return radixSortHiLo(hi, lo);
}

// ------------------------------------------------------------ grid subsample

/**
 * Per-axis cell edge of a `cells`^3 grid over `box`. A degenerate (flat) axis
 * uses the largest extent, so flat boxes still get cubic-ish cells.
 */
export function gridCellSizes(box: Box3, cells: number): [number, number, number] {
  const ext = [0, 1, 2].map((a) => box.max[a] - box.min[a]);
  const fallback = Math.max(ext[0], ext[1], ext[2]) > 0 ? Math.max(ext[0], ext[1], ext[2]) : 1;
  return ext.map((e) => (e > 0 ? e : fallback) / cells) as [number, number, number];
}

export const MAX_GRID_CELLS = 1 << 20;

export function checkGridArgs(n: number, len: number, cells: number): void {
  if (!Number.isInteger(cells) || cells < 1 || cells > MAX_GRID_CELLS) throw new RangeError(`cells must be an integer in [1, 2^20], got ${cells}`);
  if (!Number.isInteger(n) || n < 0 || n > len) throw new RangeError(`n=${n} exceeds the coordinate arrays (${len})`);
}

function cellIndex(v: number, min: number, cs: number, cells: number): number {
  const f = Math.floor((v - min) / cs);
  if (!(f >= 0)) return 0;
  return f >= cells ? cells - 1 : f;
}

/**
 * Potree-style "one point per grid cell" subsampling: cells^3 cells over `box`
 * (points outside are clamped into the border cells); in each occupied cell
 * the point closest to the cell centre is selected, ties to the lowest index.
 * Returns 1/0 flags for the first n points.
 */
export function gridSubsample(
  x: Int32Array,
  y: Int32Array,
  z: Int32Array,
  n: number,
  box: Box3,
  cells: number,
): Uint8Array {
  checkGridArgs(n, Math.min(x.length, y.length, z.length), cells);
  const [cx, cy, cz] = gridCellSizes(box, cells);
  const [mx, my, mz] = box.min;
  const best = new Map<number | string, number>();
  const bestD = new Map<number | string, number>();
  const numericKeys = cells ** 3 <= Number.MAX_SAFE_INTEGER;
  for (let i = 0; i < n; i++) {
    const px = x[i],
      py = y[i],
      pz = z[i];
    const ix = cellIndex(px, mx, cx, cells);
    const iy = cellIndex(py, my, cy, cells);
    const iz = cellIndex(pz, mz, cz, cells);
    const dx = px - (mx + (ix + 0.5) * cx);
    const dy = py - (my + (iy + 0.5) * cy);
    const dz = pz - (mz + (iz + 0.5) * cz);
    const d = dx * dx + dy * dy + dz * dz;
    const key = numericKeys ? (iz * cells + iy) * cells + ix : `${ix},${iy},${iz}`;
    const prev = bestD.get(key);
    if (prev === undefined || d < prev) {
      best.set(key, i);
      bestD.set(key, d);
    }
  }
  const flags = new Uint8Array(n);
  for (const i of best.values()) flags[i] = 1;
  return flags;
}

// ------------------------------------------------------- kNN mean distances

/** Keeps the m smallest (distance, index) pairs, sorted ascending. */
class KBest {
  readonly d: Float64Array;
  readonly i: Uint32Array;
  count = 0;
  constructor(readonly m: number) {
    this.d = new Float64Array(m);
    this.i = new Uint32Array(m);
  }
  reset(): void {
    this.count = 0;
  }
  /** Current pruning radius (squared). */
  worst(): number {
    return this.count < this.m ? Infinity : this.d[this.m - 1];
  }
  /** Insert; the caller guarantees d < worst(). Equal distances keep insertion order. */
  add(d: number, idx: number): void {
    let j = this.count < this.m ? this.count++ : this.m - 1;
    while (j > 0 && this.d[j - 1] > d) {
      this.d[j] = this.d[j - 1];
      this.i[j] = this.i[j - 1];
      j--;
    }
    this.d[j] = d;
    this.i[j] = idx;
  }
}

function meanExcludingSelf(best: KBest, self: number, k: number): number {
  let sum = 0;
  let used = 0;
  for (let m = 0; m < best.count && used < k; m++) {
    if (best.i[m] === self) continue;
    sum += Math.sqrt(best.d[m]);
    used++;
  }
  return used ? sum / used : NaN;
}

/** Brute-force O(n^2) version of {@link sorMeanDistances} (the test oracle). */
export function sorMeanDistancesBruteForce(xyz: Float32Array, k: number): Float32Array {
  const n = Math.floor(xyz.length / 3);
  const out = new Float32Array(n);
  const kk = Math.min(k, n - 1);
  if (kk <= 0) return out.fill(NaN);
  const best = new KBest(kk);
  for (let i = 0; i < n; i++) {
    best.reset();
    const qx = xyz[3 * i],
      qy = xyz[3 * i + 1],
      qz = xyz[3 * i + 2];
    for (let j = 0; j < n; j++) {
      if (j === i) continue;
      const dx = xyz[3 * j] - qx,
        dy = xyz[3 * j + 1] - qy,
        dz = xyz[3 * j + 2] - qz;
      const d = dx * dx + dy * dy + dz * dz;
      if (d < best.worst()) best.add(d, j);
    }
    out[i] = meanExcludingSelf(best, i, kk);
  }
  return out;
}

const LEAF_SIZE = 16;

/** Minimal static kd-tree (median splits on the widest axis). */
export class KdTree {
  readonly perm: Uint32Array;
  // node arrays; leaves have left = -1 and cover perm[start, end)
  private left: Int32Array;
  private right: Int32Array;
  private start: Uint32Array;
  private end: Uint32Array;
  private dim: Uint8Array;
  private split: Float64Array;
  private nodes = 0;

  constructor(readonly xyz: Float32Array) {
    const n = Math.floor(xyz.length / 3);
    this.perm = new Uint32Array(n);
    for (let i = 0; i < n; i++) this.perm[i] = i;
    const cap = Math.max(1, 2 * Math.ceil(n / (LEAF_SIZE / 2)) + 1);
    this.left = new Int32Array(cap);
    this.right = new Int32Array(cap);
    this.start = new Uint32Array(cap);
    this.end = new Uint32Array(cap);
    this.dim = new Uint8Array(cap);
    this.split = new Float64Array(cap);
    if (n > 0) this.build(0, n);
  }

  private build(lo: number, hi: number): number {
    const node = this.nodes++;
    this.start[node] = lo;
    this.end[node] = hi;
    if (hi - lo <= LEAF_SIZE) {
      this.left[node] = -1;
      return node;
    }
    const { xyz, perm } = this;
    let min0 = Infinity, min1 = Infinity, min2 = Infinity, max0 = -Infinity, max1 = -Infinity, max2 = -Infinity;
    for (let i = lo; i < hi; i++) {
      const p = 3 * perm[i];
      const a = xyz[p], b = xyz[p + 1], c = xyz[p + 2];
      if (a < min0) min0 = a;
      if (a > max0) max0 = a;
      if (b < min1) min1 = b;
      if (b > max1) max1 = b;
      if (c < min2) min2 = c;
      if (c > max2) max2 = c;
    }
    const e0 = max0 - min0, e1 = max1 - min1, e2 = max2 - min2;
    const d = e0 >= e1 && e0 >= e2 ? 0 : e1 >= e2 ? 1 : 2;
    const mid = (lo + hi) >> 1;
    this.select(lo, hi - 1, mid, d);
    this.dim[node] = d;
    this.split[node] = xyz[3 * perm[mid] + d];
    this.left[node] = this.build(lo, mid);
    this.right[node] = this.build(mid, hi);
    return node;
  }

  /** Quickselect: perm[k] gets the element of rank k (by coordinate d) in [l, r]. */
  private select(l: number, r: number, k: number, d: number): void {
    const { xyz, perm } = this;
    while (r > l) {
      const pivot = xyz[3 * perm[(l + r) >> 1] + d];
      let i = l, j = r;
      while (i <= j) {
        while (xyz[3 * perm[i] + d] < pivot) i++;
        while (xyz[3 * perm[j] + d] > pivot) j--;
        if (i <= j) {
          const t = perm[i]; perm[i] = perm[j]; perm[j] = t;
          i++;
          j--;
        }
      }
      if (k <= j) r = j;
      else if (k >= i) l = i;
      else return;
    }
  }

  /** The best.m nearest points to (qx, qy, qz), into `best`. */
  knn(qx: number, qy: number, qz: number, best: KBest): void {
    best.reset();
    if (this.nodes) this.search(0, qx, qy, qz, best);
  }

  private search(node: number, qx: number, qy: number, qz: number, best: KBest): void {
    const { xyz, perm } = this;
    if (this.left[node] < 0) {
      for (let m = this.start[node]; m < this.end[node]; m++) {
        const j = perm[m];
        const dx = xyz[3 * j] - qx, dy = xyz[3 * j + 1] - qy, dz = xyz[3 * j + 2] - qz;
        const d = dx * dx + dy * dy + dz * dz;
        if (d < best.worst()) best.add(d, j);
      }
      return;
    }
    const dd = this.dim[node];
    const diff = (dd === 0 ? qx : dd === 1 ? qy : qz) - this.split[node];
    const near = diff < 0 ? this.left[node] : this.right[node];
    const far = diff < 0 ? this.right[node] : this.left[node];
    this.search(near, qx, qy, qz, best);
    if (diff * diff < best.worst()) this.search(far, qx, qy, qz, best);
  }
}

/**
 * PCL StatisticalOutlierRemoval, first step: mean distance from each point
 * to its k nearest neighbours, excluding itself (min(k, n-1) neighbours; NaN
 * when there are none). xyz is interleaved [x0 y0 z0 x1 ...].
 */
export function sorMeanDistances(xyz: Float32Array, k: number): Float32Array {
  const n = Math.floor(xyz.length / 3);
  const out = new Float32Array(n);
  const kk = Math.min(k, n - 1);
  if (kk <= 0) return out.fill(NaN);
  const tree = new KdTree(xyz);
  const best = new KBest(kk + 1);
  for (let m = 0; m < n; m++) {
    const i = tree.perm[m]; // leaf order: cache friendly
    tree.knn(xyz[3 * i], xyz[3 * i + 1], xyz[3 * i + 2], best);
    out[i] = meanExcludingSelf(best, i, kk);
  }
  return out;
}
