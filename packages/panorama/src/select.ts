/**
 * LOD selection for a panorama: one priority queue over the node trees of every dataset drawn, ordered by
 * the angular error a node's points would leave at the panorama's position.
 *
 * The store's trees refine additively (each point in exactly one node: a child adds points to its parent's),
 * so a selection is a set of subtrees hanging from the roots. A node's angular error is its spacing (the
 * distance between its points, i.e. the gap a viewer sees when it is drawn without its children) over the
 * distance from the position to the node's box: the nearest place its points can be, so the error is never
 * under-estimated. That distance is clamped to `minDistance` (a box the position is inside has distance 0).
 *
 * A node is refined (its children become candidates) while its error is above `pixelAngle · factor`: with
 * factor 1 a node stops being refined once its points are at most one pixel apart where they are nearest,
 * which is what a splat of `spacing / (depth · pixelAngle)` pixels (the rasterizer's rule) then fills without
 * holes. Candidates are taken largest error first — measured at the child's own box, so the nodes near the
 * position come first — until the next one would pass the point budget; the roots are always drawn.
 */
import type { NodeRecord } from '@vantage/store';

/** Refinement threshold factor against the pixel angle (see above: 1 = points one pixel apart at the nearest). */
export const REFINE_FACTOR = 1;
/**
 * Nearest distance (metres) an angular error is measured at. Points nearer than this are under the viewer's
 * feet or within reach; their boxes would otherwise get an infinite error and take the whole budget first.
 */
export const MIN_DISTANCE = 1;

/** A dataset's tree as the selection sees it: nodes by key, and where its boxes sit in the render's frame. */
export interface SelectTree {
  nodes: ReadonlyMap<string, NodeRecord>;
  /** Maps a box of the dataset (its own coordinates) to an axis-aligned box in the frame; identity when absent. */
  boxToFrame?: (min: readonly number[], max: readonly number[]) => { min: number[]; max: number[] };
}

export interface SelectOptions {
  position: readonly [number, number, number];
  /** Radians per pixel of the panorama (projection.ts pixelAngle). */
  pixelAngle: number;
  /** Most points drawn (the roots are drawn whatever it is). */
  budget: number;
  factor?: number;
  minDistance?: number;
}

export interface Selected { tree: number; node: NodeRecord; error: number }

export interface Selection { nodes: Selected[]; points: number; /** Nodes refined further would have been wanted but did not fit the budget. */ truncated: boolean }

/** Distance from a point to an axis-aligned box (0 inside). */
export function boxDistance(p: readonly number[], min: readonly number[], max: readonly number[]): number {
  let s = 0;
  for (let k = 0; k < 3; k++) {
    const d = p[k] < min[k] ? min[k] - p[k] : p[k] > max[k] ? p[k] - max[k] : 0;
    s += d * d;
  }
  return Math.sqrt(s);
}

/** The children of a node that exist (childMask bit k: child key = key + k). */
export function childKeys(n: NodeRecord): string[] {
  const out: string[] = [];
  for (let k = 0; k < 8; k++) if (n.childMask & (1 << k)) out.push(n.key + k);
  return out;
}

/** A binary max-heap of candidates by error. */
class Heap {
  private items: Selected[] = [];
  get size(): number { return this.items.length; }
  push(x: Selected): void {
    const a = this.items;
    a.push(x);
    let i = a.length - 1;
    while (i > 0) {
      const p = (i - 1) >> 1;
      if (a[p].error >= x.error) break;
      a[i] = a[p]; i = p;
    }
    a[i] = x;
  }
  pop(): Selected | undefined {
    const a = this.items;
    const top = a[0];
    const last = a.pop();
    if (a.length && last) {
      let i = 0;
      for (;;) {
        const l = 2 * i + 1, r = l + 1;
        let m = i, mv = last.error;
        if (l < a.length && a[l].error > mv) { m = l; mv = a[l].error; }
        if (r < a.length && a[r].error > mv) m = r;
        if (m === i) break;
        a[i] = a[m]; i = m;
      }
      a[i] = last;
    }
    return top;
  }
}

/** The nodes to draw, in the order they were chosen (roots first, then largest error first). */
export function selectNodes(trees: readonly SelectTree[], opts: SelectOptions): Selection {
  const factor = opts.factor ?? REFINE_FACTOR, minD = opts.minDistance ?? MIN_DISTANCE;
  const threshold = opts.pixelAngle * factor;
  const errorOf = (t: SelectTree, n: NodeRecord, spacing: number): number => {
    const b = t.boxToFrame ? t.boxToFrame(n.min, n.max) : n;
    return spacing / Math.max(minD, boxDistance(opts.position, b.min, b.max));
  };
  const out: Selected[] = [];
  const heap = new Heap();
  let points = 0, truncated = false;
  // A drawn node whose own error is above the threshold offers its children; a child's priority is the
  // error its parent leaves where the child is (the gap the child fills), so near children come first.
  const offer = (tree: number, n: NodeRecord, error: number): void => {
    if (error <= threshold) return;
    const t = trees[tree];
    for (const k of childKeys(n)) {
      const c = t.nodes.get(k);
      if (c && c.numPoints > 0) heap.push({ tree, node: c, error: errorOf(t, c, n.spacing) });
    }
  };
  trees.forEach((t, i) => {
    const root = t.nodes.get('r');
    if (!root) return;
    const e = errorOf(t, root, root.spacing);
    out.push({ tree: i, node: root, error: e });
    points += root.numPoints;
    offer(i, root, e);
  });
  while (heap.size) {
    const c = heap.pop()!;
    if (c.error <= threshold) continue; // the parent's gap is already under a pixel here
    if (points + c.node.numPoints > opts.budget) { truncated = true; break; }
    out.push(c);
    points += c.node.numPoints;
    offer(c.tree, c.node, errorOf(trees[c.tree], c.node, c.node.spacing));
  }
  return { nodes: out, points, truncated };
}
