/**
 * The memory a cloud's loaded nodes hold (their arrays, GPU buffers made from them, layer columns), and LRU
 * eviction: over the budget, the nodes drawn longest ago are unloaded first, never one drawn this frame.
 */
import type { OctreeNode } from './node.ts';

export class NodeCache {
  bytes = 0;

  /** Counts `bytes` more held by the node. */
  charge(n: OctreeNode<unknown>, bytes: number): void { n.bytes += bytes; this.bytes += bytes; }

  /** The node holds nothing any more. */
  release(n: OctreeNode<unknown>): void { this.bytes -= n.bytes; n.bytes = 0; }

  /** Unloads (through `unload`, which releases) the least recently drawn nodes until the bytes fit `budget`. */
  evict<C>(nodes: Iterable<OctreeNode<C>>, frame: number, budget: number, unload: (n: OctreeNode<C>) => void): void {
    if (this.bytes <= budget) return;
    const candidates = [...nodes].filter((n) => n.loaded && n.lastVisible !== frame).sort((x, y) => x.lastVisible - y.lastVisible);
    for (const n of candidates) {
      if (this.bytes <= budget) break;
      unload(n);
    }
  }
}
