/**
 * The memory a cloud's loaded nodes hold (their arrays, GPU buffers made from them, layer columns), and LRU
 * eviction: the nodes drawn longest ago are unloaded first, never one needed now (drawn this frame, or
 * arrived since this frame's traversal and so not drawn yet).
 */
import type { OctreeNode } from './node.ts';

export class NodeCache {
  bytes = 0;

  /** Counts `bytes` more held by the node. */
  charge(n: OctreeNode<unknown>, bytes: number): void { n.bytes += bytes; this.bytes += bytes; }

  /** The node holds nothing any more. */
  release(n: OctreeNode<unknown>): void { this.bytes -= n.bytes; n.bytes = 0; }

  /**
   * Unloads (through `unload`, which releases) the least recently drawn nodes not needed now until the bytes
   * fit `limit`; whether they do. The cloud trims to its budget with it, and makes room for a wanted node's
   * estimate (limit = budget − estimate), so that a budget nearly spent on areas left behind still lets the
   * new one load.
   */
  evict<C>(nodes: Iterable<OctreeNode<C>>, frame: number, limit: number, unload: (n: OctreeNode<C>) => void): boolean {
    if (this.bytes <= limit) return true;
    const candidates = [...nodes].filter((n) => n.loaded && n.lastVisible !== frame && n.loadedFrame !== frame);
    // A child is never drawn without its parent, so it was drawn no later: on ties the deeper goes first,
    // and no loaded node is left below an unloaded one (which the traversal could not reach).
    candidates.sort((x, y) => x.lastVisible - y.lastVisible || y.level - x.level);
    for (const n of candidates) {
      if (this.bytes <= limit) break;
      unload(n);
    }
    return this.bytes <= limit;
  }
}
