/**
 * In-memory octree building with Potree-style additive refinement, on raw LAS point records.
 *
 * Points are ordered into octants by a stable counting sort per level (Morton order without 64-bit keys),
 * so every node is a contiguous range of the permutation. Bottom-up, each inner node takes the
 * point closest to the centre of every cell of its sampling grid from the points its children hold;
 * those move up, the rest stay below. Every point ends in exactly one node.
 */

export interface TreeInput {
  /** Integer coordinates relative to the subtree's cube origin, 0 ≤ v < 2^sideBits. */
  x: Int32Array;
  y: Int32Array;
  z: Int32Array;
  count: number;
  /** Subtree root key ('r' + digits) and level, side of its cube in integer units = 2^sideBits. */
  rootKey: string;
  rootLevel: number;
  sideBits: number;
  /** Sampling grid: cells per axis of each inner node. A power of two. */
  gridSize: number;
  /** Decides whether a node is split. */
  shouldSplit: (key: string, count: number, sideBits: number) => boolean;
}

export interface BuiltNode {
  key: string;
  level: number;
  sideBits: number;
  /** Indices (into the input arrays) of the points this node holds, in input order. */
  points: Uint32Array;
  childMask: number;
  leaf: boolean;
}

interface Work {
  key: string;
  level: number;
  bits: number; // side bits of this node
  start: number;
  end: number;
  children: Work[];
  childMask: number;
  /** Which of the two array sets holds this node's range. */
  buf: number;
  /** Points per octant at bit `bits - 1` (valid while the node is unsplit). */
  counts: Int32Array;
}

function octants(x: Int32Array, y: Int32Array, z: Int32Array, oct: Uint8Array, start: number, end: number, b: number, counts: Int32Array): void {
  for (let i = start; i < end; i++) {
    const o = (((x[i] >> b) & 1) << 2) | (((y[i] >> b) & 1) << 1) | ((z[i] >> b) & 1);
    oct[i] = o;
    counts[o]++;
  }
}

/** Stable counting-sort scatter of [start, end) from set `from` into the other, counting octants at bit nb. */
function scatter(
  from: number, px: Int32Array[], py: Int32Array[], pz: Int32Array[], pp: Uint32Array[], po: Uint8Array[],
  start: number, end: number, nb: number, offs: Int32Array, next: Int32Array,
): void {
  const sx = px[from], sy = py[from], sz = pz[from], sp = pp[from], so = po[from];
  const dx = px[1 - from], dy = py[1 - from], dz = pz[1 - from], dp = pp[1 - from], dO = po[1 - from];
  if (nb < 0) {
    for (let i = start; i < end; i++) {
      const d = offs[so[i]]++;
      dx[d] = sx[i]; dy[d] = sy[i]; dz[d] = sz[i]; dp[d] = sp[i];
    }
    return;
  }
  for (let i = start; i < end; i++) {
    const o = so[i];
    const d = offs[o]++;
    const xi = sx[i], yi = sy[i], zi = sz[i];
    dx[d] = xi; dy[d] = yi; dz[d] = zi; dp[d] = sp[i];
    const o2 = (((xi >> nb) & 1) << 2) | (((yi >> nb) & 1) << 1) | ((zi >> nb) & 1);
    dO[d] = o2;
    next[(o << 3) | o2]++;
  }
}

/**
 * Per-thread scratch of the sampling grid (g³ cells: 24 MB for 128). Allocating it per call made
 * worker threads fault in fresh pages concurrently, which serialises them on the kernel's mm lock.
 * `best` is left all -1 after every node, so it can be reused as it is.
 */
let scratch: { g: number; best: Int32Array; bestD: Float64Array } | undefined;
function gridScratch(g: number): { best: Int32Array; bestD: Float64Array } {
  if (scratch?.g !== g) scratch = { g, best: new Int32Array(g * g * g).fill(-1), bestD: new Float64Array(g * g * g) };
  return scratch;
}

export function buildTree(input: TreeInput): BuiltNode[] {
  const { count } = input;
  // Coordinates travel with the permutation, so every pass reads memory in order. Two sets of arrays:
  // a split scatters a node's range from the set holding it into the other one (no copy back), and
  // counts the octants of the next level on the way, so each level costs one pass over its points.
  const px = [input.x.slice(0, count), new Int32Array(count)];
  const py = [input.y.slice(0, count), new Int32Array(count)];
  const pz = [input.z.slice(0, count), new Int32Array(count)];
  const pp = [new Uint32Array(count), new Uint32Array(count)];
  const po = [new Uint8Array(count), new Uint8Array(count)]; // octant of each point at its node's split bit
  const p0 = pp[0];
  for (let i = 0; i < count; i++) p0[i] = i;

  const root: Work = { key: input.rootKey, level: input.rootLevel, bits: input.sideBits, start: 0, end: count, children: [], childMask: 0, buf: 0, counts: new Int32Array(8) };
  if (root.bits > 0) octants(px[0], py[0], pz[0], po[0], 0, count, root.bits - 1, root.counts);
  const leaves: Work[] = [];
  const stack: Work[] = [root];
  while (stack.length) {
    const w = stack.pop()!;
    const n = w.end - w.start;
    if (w.bits <= 0 || !input.shouldSplit(w.key, n, w.bits)) { leaves.push(w); continue; }
    const b = w.bits - 1;
    const counts = w.counts;
    const offs = new Int32Array(8);
    let acc = w.start;
    for (let o = 0; o < 8; o++) { offs[o] = acc; acc += counts[o]; }
    const starts = offs.slice();
    const next = new Int32Array(64); // [child octant * 8 + octant at bit b - 1]
    scatter(w.buf, px, py, pz, pp, po, w.start, w.end, b - 1, offs, next);
    for (let o = 0; o < 8; o++) {
      if (!counts[o]) continue;
      const c: Work = {
        key: w.key + o, level: w.level + 1, bits: b, start: starts[o], end: starts[o] + counts[o], children: [], childMask: 0,
        buf: 1 - w.buf, counts: next.subarray(o * 8, o * 8 + 8),
      };
      w.children.push(c);
      w.childMask |= 1 << o;
      stack.push(c);
    }
  }
  // Bring every leaf's range into the first set, where the sampling below reads positions.
  for (const w of leaves) {
    if (w.buf === 0) continue;
    px[0].set(px[1].subarray(w.start, w.end), w.start);
    py[0].set(py[1].subarray(w.start, w.end), w.start);
    pz[0].set(pz[1].subarray(w.start, w.end), w.start);
    pp[0].set(pp[1].subarray(w.start, w.end), w.start);
  }
  const x = px[0], y = py[0], z = pz[0], perm = pp[0];

  const post: Work[] = [];
  const order: Work[] = [root];
  while (order.length) {
    const w = order.pop()!;
    post.push(w);
    for (const c of w.children) order.push(c);
  }
  post.reverse(); // children before parents

  // held: positions (into perm) each node holds. Leaves hold their whole range; an inner node takes its
  // sample from what its children hold, so upper levels only look at the (small) samples below them.
  const held = new Map<Work, Uint32Array>();
  // taken[i] = serial of the node that took position i from its children (0: none yet).
  const taken = new Uint32Array(count);
  let serial = 0;
  const g = input.gridSize;
  const gBits = Math.log2(g);
  const { best, bestD } = gridScratch(g);
  const touched = new Int32Array(Math.min(g * g * g, count));

  for (const w of post) {
    if (!w.children.length) {
      const h = new Uint32Array(w.end - w.start);
      const s0 = w.start;
      for (let i = 0; i < h.length; i++) h[i] = s0 + i;
      held.set(w, h);
      continue;
    }
    serial++;
    const cellBits = Math.max(0, w.bits - gBits);
    const cs = 2 ** cellBits;
    const centre = cellBits > 0 ? cs / 2 - 0.5 : 0;
    const mask = (2 ** w.bits) - 1;
    let nt = 0;
    for (const c of w.children) {
      const h = held.get(c)!;
      for (let k = 0; k < h.length; k++) {
        const i = h[k];
        const lx = x[i] & mask, ly = y[i] & mask, lz = z[i] & mask;
        const cx = lx >> cellBits, cy = ly >> cellBits, cz = lz >> cellBits;
        const cell = (((cx << gBits) | cy) << gBits) | cz;
        const dx = lx - (cx * cs + centre), dy = ly - (cy * cs + centre), dz = lz - (cz * cs + centre);
        const d = dx * dx + dy * dy + dz * dz;
        const cur = best[cell];
        if (cur < 0) { best[cell] = i; bestD[cell] = d; touched[nt++] = cell; }
        else if (d < bestD[cell]) { best[cell] = i; bestD[cell] = d; }
      }
    }
    const mine = new Uint32Array(nt);
    for (let t = 0; t < nt; t++) {
      const cell = touched[t];
      const i = best[cell];
      mine[t] = i;
      taken[i] = serial;
      best[cell] = -1;
    }
    held.set(w, mine);
    for (const c of w.children) {
      const h = held.get(c)!;
      let k2 = 0;
      for (let k = 0; k < h.length; k++) if (taken[h[k]] !== serial) h[k2++] = h[k];
      held.set(c, h.subarray(0, k2));
    }
  }

  const out: BuiltNode[] = [];
  for (const w of post) {
    const h = held.get(w)!;
    const pts = new Uint32Array(h.length);
    let ordered = true;
    for (let k = 0; k < h.length; k++) {
      pts[k] = perm[h[k]];
      if (k && pts[k] < pts[k - 1]) ordered = false;
    }
    // Input order keeps acquisition order for the codec's deltas. Leaves already have it (the octant
    // sort is stable); samples come in grid-cell order.
    if (!ordered) pts.sort();
    out.push({ key: w.key, level: w.level, sideBits: w.bits, points: pts, childMask: w.childMask, leaf: !w.children.length });
  }
  return out;
}
