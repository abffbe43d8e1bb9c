/**
 * Several datasets in one scene (a workspace): one traversal, one point budget and one memory budget across
 * them. Every dataset keeps its own octree (a PointCloudCore), but the scene owns the load queue and the node
 * cache they share, and traverses all roots with one priority queue (traversal.ts `traverseMany`), so that the
 * budget goes to the largest screen-space errors whichever dataset they are in — not N budgets side by side.
 * Each dataset sits in the scene by its placement (placement.ts): a 4×4 matrix from the dataset's local frame
 * to the scene's; the camera is carried into each dataset's frame for culling and errors.
 */
import { NodeCache } from './cache.ts';
import type { PointCloudCore, FrameStats, SharedLoading } from './cloud.ts';
import { Frustum } from './frustum.ts';
import { LoadQueue } from './loader.ts';
import type { OctreeNode } from './node.ts';
import type { PayloadLoader } from './protocol.ts';
import { RetryTimer, type Timer } from './retry.ts';
import { traverseMany, type Budgets, type TraversalEntry, type ViewInput } from './traversal.ts';
import { invertAffine, multiply, transformPoint, type Placement } from './placement.ts';

export interface SceneMember<C> {
  id: string;
  cloud: PointCloudCore<C>;
  placement: Placement;
  /** Hidden datasets are not traversed (nothing of theirs is drawn or loaded); what they hold ages out by LRU. */
  visible: boolean;
  readonly frustum: Frustum;
  readonly inverse: number[];
}

export class SceneCore<C> {
  readonly cache = new NodeCache();
  readonly retries: RetryTimer;
  readonly queue: LoadQueue<C>;
  readonly members: SceneMember<C>[] = [];
  frame = 0;
  lastStats: FrameStats = { pointsDrawn: 0, nodesDrawn: 0, maxLevelDrawn: 0, wanted: 0 };
  /** Something arrived that should trigger a new traversal and render. */
  onChange: () => void = () => {};

  constructor(loader: PayloadLoader, timer?: Timer) {
    this.retries = new RetryTimer(() => this.onChange(), timer);
    const owner = (n: OctreeNode<C>) => n.owner as PointCloudCore<C>;
    // One queue for every dataset: each callback goes to the cloud the node belongs to.
    this.queue = new LoadQueue<C>(loader, this.retries, {
      frame: () => this.frame,
      makeRoom: (bytes, budget) => this.evictTo(budget - bytes),
      nodeRequest: (n) => owner(n).loadHost.nodeRequest(n),
      layerRequest: (n, layer) => owner(n).loadHost.layerRequest(n, layer),
      nodeLoaded: (n, r) => owner(n).loadHost.nodeLoaded(n, r),
      layerLoaded: (n, layer, columns, bytes) => owner(n).loadHost.layerLoaded(n, layer, columns, bytes),
      layerRetryDue: (n) => owner(n).loadHost.layerRetryDue(n),
      onChange: () => this.onChange(),
    });
  }

  /** What a member cloud must be constructed with (its `shared` argument). */
  get shared(): SharedLoading<C> { return { cache: this.cache, queue: this.queue }; }

  add(id: string, cloud: PointCloudCore<C>, placement: Placement): SceneMember<C> {
    const m: SceneMember<C> = { id, cloud, placement, visible: true, frustum: new Frustum(), inverse: invertAffine(placement.matrix) };
    this.members.push(m);
    return m;
  }

  member(id: string): SceneMember<C> | undefined { return this.members.find((m) => m.id === id); }

  /** Traverse every visible dataset for a camera in the scene's frame; draw, evict, load. */
  update(view: ViewInput, b: Budgets): FrameStats {
    this.frame++;
    const active = this.members.filter((m) => m.visible && m.cloud.root);
    const entries: TraversalEntry<C>[] = active.map((m) => {
      // The camera in the dataset's frame: clip = VP · M · local, eye = M⁻¹ · eye.
      const vp = multiply(Array.from(view.viewProjection), m.placement.matrix);
      m.frustum.setFromMatrix(vp);
      return { root: m.cloud.root!, frustum: m.frustum, view: { ...view, viewProjection: vp, eye: transformPoint(m.inverse, view.eye) } };
    });
    const t = traverseMany(entries, b, this.frame, (n) => void (n.owner as PointCloudCore<C>).hierarchy.load(n.key));
    let points = 0, nodes = 0;
    for (const m of this.members) {
      const i = active.indexOf(m);
      const vis = i >= 0 ? t.visible[i] : [];
      const s = m.cloud.applyFrame(vis, this.frame, vis.reduce((x, n) => Math.max(x, n.level), 0));
      points += s.pointsDrawn; nodes += s.nodesDrawn;
    }
    this.evictTo(b.memoryBytes);
    this.queue.plan(t.wanted, b);
    this.lastStats = { pointsDrawn: points, nodesDrawn: nodes, maxLevelDrawn: t.maxLevel, wanted: t.wanted.length };
    return this.lastStats;
  }

  /** Unloads the least recently drawn nodes of any dataset (never one needed now) until the memory held fits. */
  evictTo(limit: number): boolean {
    const all = this.members.flatMap((m) => [...m.cloud.nodes.values()]);
    return this.cache.evict(all, this.frame, limit, (n) => (n.owner as PointCloudCore<C>).unload(n));
  }

  get memoryBytes(): number { return this.cache.bytes; }
  get loading(): number { return this.members.reduce((s, m) => s + m.cloud.loading, 0); }
  get loadedCount(): number { return this.members.reduce((s, m) => s + m.cloud.loadedCount, 0); }
  /** Nothing in flight and nothing wanted that the budgets allow, in any dataset. */
  get settled(): boolean { return this.retries.due === 0 && this.members.every((m) => m.cloud.settled); }
}
