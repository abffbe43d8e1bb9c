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
  // Coordinates travel with the permutation, so every pass reads memory in order.
  const x = input.x.slice(0, count);
  const y = input.y.slice(0, count);
  const z = input.z.slice(0, count);
  const perm = new Uint32Array(count);
  for (let i = 0; i < count; i++) perm[i] = i;
  const tp = new Uint32Array(count);
  const tx = new Int32Array(count), ty = new Int32Array(count), tz = new Int32Array(count);
  const counts = new Int32Array(8);
  const oct = new Uint8Array(count);

  const root: Work = { key: input.rootKey, level: input.rootLevel, bits: input.sideBits, start: 0, end: count, children: [], childMask: 0 };
  const stack: Work[] = [root];
  while (stack.length) {
    const w = stack.pop()!;
    const n = w.end - w.start;
    if (w.bits <= 0 || !input.shouldSplit(w.key, n, w.bits)) continue;
    const b = w.bits - 1;
    counts.fill(0);
    for (let i = w.start; i < w.end; i++) {
      const o = (((x[i] >> b) & 1) << 2) | (((y[i] >> b) & 1) << 1) | ((z[i] >> b) & 1);
      oct[i] = o;
      counts[o]++;
    }
    const offs = new Int32Array(8);
    let acc = w.start;
    for (let o = 0; o < 8; o++) { offs[o] = acc; acc += counts[o]; }
    const starts = offs.slice();
    for (let i = w.start; i < w.end; i++) {
      const d = offs[oct[i]]++;
      tp[d] = perm[i]; tx[d] = x[i]; ty[d] = y[i]; tz[d] = z[i];
    }
    perm.set(tp.subarray(w.start, w.end), w.start);
    x.set(tx.subarray(w.start, w.end), w.start);
    y.set(ty.subarray(w.start, w.end), w.start);
    z.set(tz.subarray(w.start, w.end), w.start);
    for (let o = 0; o < 8; o++) {
      if (!counts[o]) continue;
      const c: Work = { key: w.key + o, level: w.level + 1, bits: b, start: starts[o], end: starts[o] + counts[o], children: [], childMask: 0 };
      w.children.push(c);
      w.childMask |= 1 << o;
      stack.push(c);
    }
  }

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
      for (let i = 0; i < h.length; i++) h[i] = w.start + i;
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
