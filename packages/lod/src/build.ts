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

export function buildTree(input: TreeInput): BuiltNode[] {
  const { x, y, z, count } = input;
  const perm = new Uint32Array(count);
  for (let i = 0; i < count; i++) perm[i] = i;
  const tmp = new Uint32Array(count);
  const counts = new Int32Array(8);

  const root: Work = { key: input.rootKey, level: input.rootLevel, bits: input.sideBits, start: 0, end: count, children: [], childMask: 0 };
  const stack: Work[] = [root];
  while (stack.length) {
    const w = stack.pop()!;
    const n = w.end - w.start;
    if (w.bits <= 0 || !input.shouldSplit(w.key, n, w.bits)) continue;
    const b = w.bits - 1;
    counts.fill(0);
    for (let i = w.start; i < w.end; i++) {
      const p = perm[i];
      counts[(((x[p] >> b) & 1) << 2) | (((y[p] >> b) & 1) << 1) | ((z[p] >> b) & 1)]++;
    }
    const offs = new Int32Array(8);
    let acc = w.start;
    for (let o = 0; o < 8; o++) { offs[o] = acc; acc += counts[o]; }
    const starts = offs.slice();
    for (let i = w.start; i < w.end; i++) {
      const p = perm[i];
      const o = (((x[p] >> b) & 1) << 2) | (((y[p] >> b) & 1) << 1) | ((z[p] >> b) & 1);
      tmp[offs[o]++] = p;
    }
    perm.set(tmp.subarray(w.start, w.end), w.start);
    for (let o = 0; o < 8; o++) {
      if (!counts[o]) continue;
      const c: Work = { key: w.key + o, level: w.level + 1, bits: b, start: starts[o], end: starts[o] + counts[o], children: [], childMask: 0 };
      w.children.push(c);
      w.childMask |= 1 << o;
      stack.push(c);
    }
  }

  // owner[i] = level of the node that holds point perm-index i (leaves hold everything at first).
  const owner = new Uint8Array(count);
  const post: Work[] = [];
  const order: Work[] = [root];
  while (order.length) {
    const w = order.pop()!;
    post.push(w);
    for (const c of w.children) order.push(c);
  }
  post.reverse(); // children before parents
  for (const w of post) if (!w.children.length) owner.fill(w.level, w.start, w.end);

  const g = input.gridSize;
  const gBits = Math.log2(g);
  const cells = g * g * g;
  const best = new Int32Array(cells).fill(-1);
  const bestD = new Float64Array(cells);
  const touched = new Int32Array(Math.min(cells, count));

  for (const w of post) {
    if (!w.children.length) continue;
    const childLevel = w.level + 1;
    // Grid cell size in integer units: side / g (at least one unit).
    const cellBits = Math.max(0, w.bits - gBits);
    const half = cellBits > 0 ? 2 ** (cellBits - 1) : 0.5;
    const mask = (2 ** w.bits) - 1;
    let nt = 0;
    for (let i = w.start; i < w.end; i++) {
      if (owner[i] !== childLevel) continue;
      const p = perm[i];
      const lx = x[p] & mask, ly = y[p] & mask, lz = z[p] & mask;
      const cx = lx >> cellBits, cy = ly >> cellBits, cz = lz >> cellBits;
      const cell = (((cx << gBits) | cy) << gBits) | cz;
      const dx = lx - (cx * 2 ** cellBits + half - 0.5);
      const dy = ly - (cy * 2 ** cellBits + half - 0.5);
      const dz = lz - (cz * 2 ** cellBits + half - 0.5);
      const d = dx * dx + dy * dy + dz * dz;
      const cur = best[cell];
      if (cur < 0) { best[cell] = i; bestD[cell] = d; touched[nt++] = cell; }
      else if (d < bestD[cell]) { best[cell] = i; bestD[cell] = d; }
    }
    for (let t = 0; t < nt; t++) {
      const cell = touched[t];
      owner[best[cell]] = w.level;
      best[cell] = -1;
    }
  }

  const out: BuiltNode[] = [];
  for (const w of post) {
    let n = 0;
    for (let i = w.start; i < w.end; i++) if (owner[i] === w.level) n++;
    const pts = new Uint32Array(n);
    let k = 0;
    for (let i = w.start; i < w.end; i++) if (owner[i] === w.level) pts[k++] = perm[i];
    pts.sort(); // input order: keeps acquisition order for the codec's deltas
    out.push({ key: w.key, level: w.level, sideBits: w.bits, points: pts, childMask: w.childMask, leaf: !w.children.length });
  }
  return out;
}
