/**
 * Screen-space-error traversal (Potree-style): from the root, nodes are taken largest projected error first;
 * a loaded node is drawn and its children queued while its error exceeds the budget's max SSE, an unloaded
 * one is wanted (in the same priority order); the point budget ends the walk.
 */
import type { Vec3 } from '../api.ts';
import { distanceToBox, type Frustum } from './frustum.ts';
import { Heap } from './heap.ts';
import { NodeState, type OctreeNode } from './node.ts';

export interface Budgets { pointBudget: number; memoryBytes: number; maxSSE: number }

/** The camera as plain numbers, in the cloud's local frame. */
export interface ViewInput {
  /** Projection × view matrix, 16 numbers column-major (WebGL clip space). */
  viewProjection: ArrayLike<number>;
  eye: Vec3;
  /** Near plane distance: the smallest distance an error is divided by. */
  near: number;
  /** Pixels per unit of size at unit distance: viewport height / (2 tan(vertical fov / 2)). */
  pixelsPerUnit: number;
}

export interface Traversal<C> {
  /** Drawn this frame, in traversal order (parents before their children). */
  visible: OctreeNode<C>[];
  /** Not loaded, wanted, highest priority first. */
  wanted: OctreeNode<C>[];
  maxLevel: number;
}

/**
 * Walks the tree for one frame and stamps drawn nodes with `frame`. `needHierarchy` is called for a drawn
 * node that should refine but whose children's page is not fetched (and not being fetched).
 */
export function traverse<C>(
  root: OctreeNode<C>, frustum: Frustum, view: ViewInput, b: Budgets, frame: number, needHierarchy: (n: OctreeNode<C>) => void,
): Traversal<C> {
  const t = traverseMany([{ root, frustum, view }], b, frame, needHierarchy);
  return { visible: t.visible[0], wanted: t.wanted, maxLevel: t.maxLevel };
}

/** One cloud of a scene: its root, and the camera in the cloud's own local frame. */
export interface TraversalEntry<C> { root: OctreeNode<C>; frustum: Frustum; view: ViewInput }

/**
 * The traversal over several clouds at once (a workspace scene): one priority queue over every cloud's nodes,
 * so the one point budget goes to the largest errors on screen whichever dataset they belong to. Each cloud's
 * errors are measured with the camera in its own frame. `visible[i]` is what cloud i draws; `wanted` is merged,
 * highest priority first.
 */
export function traverseMany<C>(
  entries: readonly TraversalEntry<C>[], b: Budgets, frame: number, needHierarchy: (n: OctreeNode<C>) => void,
): { visible: OctreeNode<C>[][]; wanted: OctreeNode<C>[]; maxLevel: number } {
  const sse = (e: TraversalEntry<C>, n: OctreeNode<C>, err: number) =>
    (err * e.view.pixelsPerUnit) / Math.max(distanceToBox(n.box, e.view.eye), e.view.near);
  const heap = new Heap<[number, OctreeNode<C>]>();
  const visible: OctreeNode<C>[][] = entries.map(() => []);
  const wanted: OctreeNode<C>[] = [];
  let points = 0, maxLevel = 0, drawn = 0;
  entries.forEach((e, i) => { if (e.frustum.intersectsBox(e.root.box)) heap.push([i, e.root], Infinity); });
  for (let item = heap.pop(); item; item = heap.pop()) {
    const [i, n] = item, e = entries[i];
    if (points + n.info.numPoints > b.pointBudget && drawn > 0) break;
    points += n.info.numPoints;
    if (!n.loaded) { if (n.state === NodeState.None) wanted.push(n); continue; }
    visible[i].push(n);
    drawn++;
    n.lastVisible = frame;
    maxLevel = Math.max(maxLevel, n.level);
    if (!n.info.childMask || sse(e, n, n.info.geometricError) <= b.maxSSE) continue;
    if (n.hierarchyPending) { if (!n.hierarchyLoading) needHierarchy(n); continue; }
    for (const c of n.children) {
      if (c && e.frustum.intersectsBox(c.box)) heap.push([i, c], sse(e, c, c.info.spacing));
    }
  }
  return { visible, wanted, maxLevel };
}

/**
 * Adaptive point size: per drawn node, the finest spacing drawn under each octant (its own where that
 * octant's child is not drawn). Children first, so each node reads its children's result of this frame.
 */
export function adaptSpacing<C>(visible: readonly OctreeNode<C>[], frame: number): void {
  for (let i = visible.length - 1; i >= 0; i--) {
    const n = visible[i];
    let m = n.info.spacing;
    for (let o = 0; o < 8; o++) {
      const c = n.children[o];
      const s = c && c.lastVisible === frame ? c.minDrawnSpacing : n.info.spacing;
      n.octSpacing[o] = s; m = Math.min(m, s);
    }
    n.minDrawnSpacing = m;
  }
}
