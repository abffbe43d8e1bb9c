/**
 * Plain TypeScript reference implementations of the kNN kernels: the oracle
 * for the tests and the baseline for bench.ts (test code, not shipped in src/).
 * Semantics are identical to the C++ kernels, so results must match to
 * float rounding.
 */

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
