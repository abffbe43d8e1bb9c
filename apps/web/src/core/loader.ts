/**
 * The load queue: keeps the loader (the worker pool) busy with what the traversal wants, in its priority
 * order and within the memory budget (evicting what is not needed now to make room), and fetches the layer
 * columns loaded nodes need (those drawn this frame first); retries what fails. Node loads take the loader's
 * room; layer payloads (small, and cheap to decode) have an allowance of their own, so that colouring by a
 * layer does not hold back refinement.
 */
import type { LayerInfo } from '../api.ts';
import type { LayerColumn } from '@vantage/codec';
import { NodeState, type OctreeNode } from './node.ts';
import type { LayerRequest, LayerResult, NodeRequest, NodeResult, PayloadLoader } from './protocol.ts';
import type { RetryTimer } from './retry.ts';
import type { Budgets } from './traversal.ts';

/** A node's estimated memory per point while it is not loaded yet (positions, colour, attributes, GPU copies). */
const BYTES_PER_POINT_ESTIMATE = 40;
/** Layer payload requests in flight at most. */
const LAYER_FETCHES = 6;

/** What the queue needs of its cloud. */
export interface LoadHost<C> {
  frame(): number;
  /** Evicts what is not needed now until `bytes` more fit in `budget`; whether they do. */
  makeRoom(bytes: number, budget: number): boolean;
  nodeRequest(n: OctreeNode<C>): NodeRequest;
  layerRequest(n: OctreeNode<C>, layer: LayerInfo): LayerRequest;
  /** A node's points arrived (`r` has no error). */
  nodeLoaded(n: OctreeNode<C>, r: NodeResult): void;
  /** A layer's columns for a node arrived (null: none here, or the last try failed). */
  layerLoaded(n: OctreeNode<C>, layer: LayerInfo, columns: Record<string, LayerColumn> | null, bytes: number): void;
  /** A failed layer request may be made again (if the node still wants it). */
  layerRetryDue(n: OctreeNode<C>): void;
  onChange(): void;
}

export class LoadQueue<C> {
  /** Node keys in the order they were requested (retries included). */
  readonly requested: string[] = [];
  /** Layer column requests (`<layer>/<key>`), in order: geometry is never refetched for them. */
  readonly layerRequested: string[] = [];
  /** The last dispatch stopped at the memory budget. */
  memoryBlocked = false;
  layerInFlight = 0;
  /** The estimates of the nodes in flight: counted as held, so that a pool's worth of loads cannot overshoot the budget. */
  private reserved = 0;
  private wanted: OctreeNode<C>[] = [];
  private budgets: Budgets | null = null;
  private layerQueue: { node: OctreeNode<C>; layer: LayerInfo }[] = [];
  /** Layer requests queued, in flight or waiting for a retry (`<layer>/<key>`). */
  private layerPending = new Set<string>();

  constructor(private readonly loader: PayloadLoader, private readonly retries: RetryTimer, private readonly host: LoadHost<C>) {}

  /** This frame's wanted nodes (highest priority first) and budgets; then fills the loader. */
  plan(wanted: OctreeNode<C>[], b: Budgets): void {
    this.wanted = wanted;
    this.budgets = b;
    this.dispatchNodes();
  }

  get wantedCount(): number { return this.wanted.filter((n) => n.state === NodeState.None).length; }
  /** No layer columns queued or in flight. */
  get layersIdle(): boolean { return this.layerInFlight === 0 && this.layerQueue.length === 0; }

  /** Asks for a layer's columns of a loaded node (once: again only after a failure's retry is due). */
  requestLayer(node: OctreeNode<C>, layer: LayerInfo): void {
    const id = `${layer.name}/${node.key}`;
    if (this.layerPending.has(id)) return;
    this.layerPending.add(id);
    this.layerQueue.push({ node, layer });
    this.pumpLayers();
  }

  /** Forgets the queued layer requests (the coloured attribute changed); those in flight still land. */
  dropQueuedLayers(): void {
    for (const q of this.layerQueue) this.layerPending.delete(`${q.layer.name}/${q.node.key}`);
    this.layerQueue = [];
  }

  /**
   * Sends the wanted nodes while the loader has room and the memory budget allows, making room for each by
   * evicting what is not needed now: memory held by areas left behind must not keep the new one from loading.
   */
  private dispatchNodes(): void {
    const b = this.budgets;
    if (!b) return;
    this.memoryBlocked = false;
    for (const n of this.wanted) {
      if (!this.loader.hasRoom) break;
      if (n.state !== NodeState.None) continue;
      const estimate = n.info.numPoints * BYTES_PER_POINT_ESTIMATE;
      if (!this.host.makeRoom(this.reserved + estimate, b.memoryBytes)) { this.memoryBlocked = true; break; }
      n.state = NodeState.Loading;
      this.requested.push(n.key);
      this.reserved += estimate;
      void this.loader.loadNode(this.host.nodeRequest(n)).then((r) => { this.reserved -= estimate; this.nodeDone(n, r); });
    }
  }

  private nodeDone(n: OctreeNode<C>, r: NodeResult): void {
    if (r.error) {
      console.warn(`node ${n.key}: ${r.error}`);
      n.state = NodeState.Failed;
      this.retries.retry(++n.failures, () => { if (n.state === NodeState.Failed) n.state = NodeState.None; });
    } else this.host.nodeLoaded(n, r);
    // keep the workers busy without waiting for the next traversal (frames can be slow)
    this.dispatchNodes();
    this.host.onChange();
  }

  /** Sends queued layer requests within the allowance, those of nodes drawn this frame first. */
  private pumpLayers(): void {
    while (this.layerInFlight < LAYER_FETCHES && this.layerQueue.length) {
      const frame = this.host.frame();
      const i = Math.max(0, this.layerQueue.findIndex((q) => q.node.lastVisible === frame));
      const { node, layer } = this.layerQueue.splice(i, 1)[0];
      const id = `${layer.name}/${node.key}`;
      if (!node.data) { this.layerPending.delete(id); continue; } // evicted while queued
      this.layerInFlight++;
      this.layerRequested.push(id);
      void this.loader.loadLayer(this.host.layerRequest(node, layer)).then((r) => this.layerDone(node, layer, r));
    }
  }

  private layerDone(node: OctreeNode<C>, layer: LayerInfo, r: LayerResult): void {
    const id = `${layer.name}/${node.key}`;
    this.layerInFlight--;
    if (r.error) {
      console.warn(`layer ${layer.name} node ${node.key}: ${r.error}`);
      const failures = (node.layerFailures.get(layer.name) ?? 0) + 1;
      node.layerFailures.set(layer.name, failures);
      // the request stays pending until the retry is due, so that it is not queued again meanwhile
      const again = this.retries.retry(failures, () => { this.layerPending.delete(id); this.host.layerRetryDue(node); });
      if (!again) { this.layerPending.delete(id); this.host.layerLoaded(node, layer, null, 0); } // drawn as no data
    } else {
      this.layerPending.delete(id);
      this.host.layerLoaded(node, layer, r.columns, r.bytes);
    }
    this.pumpLayers();
    this.host.onChange();
  }
}
