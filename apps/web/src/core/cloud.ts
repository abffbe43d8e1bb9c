/**
 * One dataset's octree on the client, without a renderer: paged hierarchy, SSE traversal under point and
 * memory budgets, the load queue over a loader (the worker pool), LRU eviction, attribute layers. A renderer
 * subclasses it and implements the four hooks (three/pointcloud.ts for three.js), as 3DTilesRendererJS's
 * renderers do with its TilesRendererBase.
 */
import { layerAttribute, type DatasetInfo, type LayerInfo, type Vec3 } from '../api.ts';
import type { LayerColumn } from '@vantage/codec';
import { NodeCache } from './cache.ts';
import { Frustum } from './frustum.ts';
import { Hierarchy } from './hierarchy.ts';
import { LoadQueue } from './loader.ts';
import { NodeState, type OctreeNode } from './node.ts';
import type { LayerRequest, NodeRequest, NodeResult, PayloadLoader, TileSource } from './protocol.ts';
import { RetryTimer, type Timer } from './retry.ts';
import { adaptSpacing, traverse, type Budgets, type ViewInput } from './traversal.ts';
import type { LoadHost } from './loader.ts';
import type { ValueSource } from './values.ts';

export interface FrameStats { pointsDrawn: number; nodesDrawn: number; maxLevelDrawn: number; wanted: number }

/**
 * The renderer's per-point inputs fed from a chosen attribute: `value` (what attribute styles colour by) and
 * `mask` (a filter: only points whose mask value is 1 are drawn, e.g. a layer's significance flag).
 */
export const CHANNELS = ['value', 'mask'] as const;
export type Channel = (typeof CHANNELS)[number];

/**
 * What a cloud shares with the others of a scene (core/scene.ts): one memory account, one load queue (one
 * priority order over every dataset's nodes); the frame counter is the scene's (applyFrame).
 */
export interface SharedLoading<C> { cache: NodeCache; queue: LoadQueue<C> }

export abstract class PointCloudCore<C> {
  readonly origin: Vec3;
  readonly cube: { min: Vec3; size: Vec3 };
  readonly hierarchy: Hierarchy<C>;
  readonly cache: NodeCache;
  readonly queue: LoadQueue<C>;
  readonly retries: RetryTimer;
  /** What the load queue calls back for this cloud's nodes (the scene's queue routes by `node.owner`). */
  readonly loadHost: LoadHost<C>;
  /** Frames traversed so far; a node drawn in frame f has lastVisible f. */
  frame = 0;
  bytesReceived = 0;
  readonly loadedOrder: string[] = [];
  /** The attribute that feeds each of the renderer's channels (null: none). */
  readonly channels: Record<Channel, string | null> = { value: null, mask: null };
  lastStats: FrameStats = { pointsDrawn: 0, nodesDrawn: 0, maxLevelDrawn: 0, wanted: 0 };
  /** Called when something arrived that should trigger a new traversal and render. */
  onChange: () => void = () => {};
  private visible: OctreeNode<C>[] = [];
  private readonly frustum = new Frustum();
  private readonly rgbShift: number;
  private readonly base: Record<string, number> = {};

  constructor(readonly info: DatasetInfo, private readonly source: TileSource, loader: PayloadLoader, timer?: Timer, shared?: SharedLoading<C>) {
    this.cube = info.cube;
    // Scene origin near the data: the centre of the data bounds, rounded to whole metres.
    this.origin = [0, 1, 2].map((i) => Math.round((info.min[i] + info.max[i]) / 2)) as Vec3;
    const dim = (n: string) => info.dimensions.find((d) => d.name === n);
    this.rgbShift = (dim('red')?.max ?? 65535) > 255 ? 8 : 0;
    for (const d of info.dimensions) if (/64/.test(d.type)) this.base[d.name] = d.min ?? 0;
    this.retries = new RetryTimer(() => this.onChange(), timer);
    this.hierarchy = new Hierarchy<C>(source, this, this.retries, () => this.onChange());
    this.loadHost = {
      frame: () => this.frame,
      makeRoom: (bytes, budget) => this.evictTo(budget - bytes),
      nodeRequest: (n) => this.nodeRequest(n),
      layerRequest: (n, layer) => this.layerRequest(n, layer),
      nodeLoaded: (n, r) => this.nodeLoaded(n, r),
      layerLoaded: (n, layer, columns, bytes) => this.layerLoaded(n, layer, columns, bytes),
      layerRetryDue: (n) => this.refreshValue(n),
      onChange: () => this.onChange(),
    };
    this.cache = shared?.cache ?? new NodeCache();
    this.queue = shared?.queue ?? new LoadQueue<C>(loader, this.retries, this.loadHost);
  }

  // ---- the renderer's hooks ----

  /** A node's points arrived: make what draws them, hidden until `draw` lists the node. */
  protected abstract createContent(n: OctreeNode<C>, r: NodeResult): C;
  /** The node is evicted: free what `createContent` made. */
  protected abstract disposeContent(n: OctreeNode<C>, content: C): void;
  /** Show exactly `visible` (every one has content); `previous` is what the last frame showed. */
  protected abstract draw(visible: readonly OctreeNode<C>[], previous: readonly OctreeNode<C>[]): void;
  /**
   * Feed the node's `channel` input from `source` (core/values.ts `fillValues`); null: no attribute selected, or
   * one this node lacks. Called when the selection changes, when a node loads while one is selected, and when
   * a layer's columns arrive. Memory the renderer allocates for it is counted through `cache.charge`.
   */
  protected abstract setValues(n: OctreeNode<C>, source: ValueSource | null, channel: Channel): void;

  // ---- driving it ----

  async init(): Promise<void> { await this.hierarchy.load('r'); }

  /** Traverse, choose what to draw and what to load; returns what is drawn this frame. */
  update(view: ViewInput, b: Budgets): FrameStats {
    this.frame++;
    const root = this.hierarchy.root;
    if (!root) return this.lastStats;
    this.frustum.setFromMatrix(view.viewProjection);
    const t = traverse(root, this.frustum, view, b, this.frame, (n) => void this.hierarchy.load(n.key));
    adaptSpacing(t.visible, this.frame);
    this.draw(t.visible, this.visible);
    this.visible = t.visible;
    this.evictTo(b.memoryBytes);
    this.queue.plan(t.wanted, b); // already in priority order
    this.lastStats = { pointsDrawn: t.visible.reduce((s, n) => s + n.info.numPoints, 0), nodesDrawn: t.visible.length, maxLevelDrawn: t.maxLevel, wanted: t.wanted.length };
    return this.lastStats;
  }

  /**
   * A scene's traversal chose `visible` for this cloud (core/scene.ts): draw exactly these. `frame` is the
   * scene's frame counter, shared so that the LRU order compares across its clouds.
   */
  applyFrame(visible: OctreeNode<C>[], frame: number, maxLevel: number): FrameStats {
    this.frame = frame;
    adaptSpacing(visible, frame);
    this.draw(visible, this.visible);
    this.visible = visible;
    this.lastStats = { pointsDrawn: visible.reduce((s, n) => s + n.info.numPoints, 0), nodesDrawn: visible.length, maxLevelDrawn: maxLevel, wanted: 0 };
    return this.lastStats;
  }

  /** What this cloud draws now. */
  get drawn(): readonly OctreeNode<C>[] { return this.visible; }

  /** The attribute that feeds the generic `value` input. */
  get valueAttribute(): string | null { return this.channels.value; }

  /** Select which attribute feeds the generic `value` input. */
  setValue(name: string | null): void { this.setChannel('value', name); }

  /** Select which attribute feeds a channel (`mask`: only points where it is 1 are drawn). */
  setChannel(channel: Channel, name: string | null): void {
    if (name === this.channels[channel]) return;
    this.channels[channel] = name;
    this.queue.dropQueuedLayers();
    for (const n of this.hierarchy.nodes.values()) this.refreshValue(n, channel);
  }

  valueBase(name: string): number { return this.base[name] ?? 0; }

  /** The root node's values of an attribute (a uniform subsample of the dataset), once they are loaded. */
  rootSample(name: string): { values: ArrayLike<number>; noData: number | null } | null {
    const r = this.hierarchy.root;
    if (!r || r.content === undefined) return null;
    const s = this.valueSource(r, name);
    return s?.values ? { values: s.values, noData: s.noData } : null;
  }

  // ---- state, for the viewer's stats and the test hook ----

  get root(): OctreeNode<C> | undefined { return this.hierarchy.root; }
  get nodes(): ReadonlyMap<string, OctreeNode<C>> { return this.hierarchy.nodes; }
  get memoryBytes(): number { return this.cache.bytes; }
  get requested(): readonly string[] { return this.queue.requested; }
  get layerRequested(): readonly string[] { return this.queue.layerRequested; }
  get loading(): number { return this.hierarchy.loading; }
  get loadedCount(): number { return this.hierarchy.loadedCount; }
  get wantedCount(): number { return this.queue.wantedCount; }
  /** Nothing in flight and nothing wanted that the budgets allow. */
  get settled(): boolean {
    return this.hierarchy.inFlight === 0 && this.retries.due === 0 && this.loading === 0 && this.queue.layersIdle
      && (this.wantedCount === 0 || this.queue.memoryBlocked);
  }
  drawnKeys(): string[] { return this.visible.map((n) => n.key); }

  // ---- what the load queue calls ----

  private nodeRequest(n: OctreeNode<C>): NodeRequest {
    const i = this.info;
    return { url: this.source.nodeUrl(n.key), centre: n.centre, scale: i.scale, offset: i.offset, rgbShift: this.rgbShift, base: this.base, headers: this.source.headers() };
  }

  private layerRequest(n: OctreeNode<C>, layer: LayerInfo): LayerRequest {
    return { url: this.source.layerUrl(layer, n.key), count: n.info.numPoints, headers: this.source.headers() };
  }

  private nodeLoaded(n: OctreeNode<C>, r: NodeResult): void {
    this.bytesReceived += r.bytes;
    n.data = r;
    n.content = this.createContent(n, r);
    this.cache.charge(n, r.positions.byteLength + r.rgb.byteLength + Object.values(r.attrs).reduce((s, a) => s + a.byteLength, 0));
    n.state = NodeState.Loaded;
    n.loadedFrame = this.frame;
    this.loadedOrder.push(n.key);
    if (CHANNELS.some((c) => this.channels[c])) this.refreshValue(n);
  }

  private layerLoaded(n: OctreeNode<C>, layer: LayerInfo, columns: Record<string, LayerColumn> | null, bytes: number): void {
    if (!n.data) return; // evicted meanwhile
    this.cache.charge(n, bytes);
    n.layers.set(layer.name, columns);
    this.refreshValue(n);
  }

  /** Unloads the least recently drawn nodes not needed now until the memory held fits `limit`; whether it does. */
  private evictTo(limit: number): boolean {
    return this.cache.evict(this.hierarchy.nodes.values(), this.frame, limit, (n) => this.unload(n));
  }

  /** Frees a loaded node (the scene's eviction calls it for the node's owner). */
  unload(n: OctreeNode<C>): void {
    if (n.content !== undefined) this.disposeContent(n, n.content);
    n.content = undefined; n.data = undefined;
    n.layers.clear(); n.layerFailures.clear();
    this.cache.release(n);
    n.state = NodeState.None;
  }

  /** Hands a node with content its channels' sources (asking for a layer's columns the node lacks). */
  private refreshValue(n: OctreeNode<C>, only?: Channel): void {
    if (n.content === undefined) return;
    for (const c of only ? [only] : CHANNELS) {
      // A channel never used for this node stays without a buffer (the renderer makes one on first use).
      if (this.channels[c] || c === 'value' || only) this.setValues(n, this.valueSource(n, this.channels[c]), c);
    }
  }

  private valueSource(n: OctreeNode<C>, name: string | null): ValueSource | null {
    const la = name ? layerAttribute(this.info, name) : undefined;
    if (la) {
      const cols = n.layers.get(la.layer.name);
      if (cols === undefined) this.queue.requestLayer(n, la.layer);
      return { layer: true, values: cols?.[la.attribute.name], noData: la.attribute.noData === 'NaN' ? NaN : la.attribute.noData };
    }
    const values = name ? (n.data?.attrs[name] as unknown as ArrayLike<number> | undefined) : undefined;
    return values ? { layer: false, values, noData: null } : null;
  }
}
