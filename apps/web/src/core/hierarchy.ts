/**
 * The paged hierarchy: the root page first, deeper pages when the traversal reaches a node whose children are
 * on a page not fetched yet (`more` keys). A page that fails is retried (retry.ts); after the last try its
 * owner is drawn as a leaf.
 */
import { NodeState, OctreeNode, type CloudFrame } from './node.ts';
import type { TileSource } from './protocol.ts';
import type { RetryTimer } from './retry.ts';

export class Hierarchy<C> {
  readonly nodes = new Map<string, OctreeNode<C>>();
  root?: OctreeNode<C>;
  /** Pages being fetched. */
  inFlight = 0;

  constructor(
    private readonly source: Pick<TileSource, 'hierarchy'>, private readonly frame: CloudFrame,
    private readonly retries: RetryTimer, private readonly onChange: () => void,
  ) {}

  /** Fetches the page rooted at `key` and adds its nodes. Only the root page's failure is thrown. */
  async load(key: string): Promise<void> {
    this.inFlight++;
    const owner = this.nodes.get(key);
    if (owner) owner.hierarchyLoading = true;
    let retry = false;
    try {
      const page = await this.source.hierarchy(key);
      this.add(page.nodes, page.more);
      if (owner) owner.hierarchyPending = false;
    } catch (e) {
      console.warn(`hierarchy page ${key}: ${(e as Error).message}`);
      if (!owner) throw e;
      // hierarchyLoading stays set until the retry is due, so the traversal does not ask again meanwhile
      retry = this.retries.retry(++owner.hierarchyFailures, () => { owner.hierarchyLoading = false; });
      if (!retry) owner.hierarchyPending = false; // drawn as a leaf from now on
    } finally {
      if (owner && !retry) owner.hierarchyLoading = false;
      this.inFlight--;
      this.onChange();
    }
  }

  private add(list: OctreeNode<C>['info'][], more: string[]): void {
    const sorted = [...list].sort((a, b) => a.key.length - b.key.length);
    for (const n of sorted) {
      if (this.nodes.has(n.key)) continue;
      const parent = this.nodes.get(n.key.slice(0, -1));
      const node = new OctreeNode<C>(n, parent, this.frame);
      this.nodes.set(n.key, node);
      if (parent) parent.children[n.key.charCodeAt(n.key.length - 1) - 48] = node;
      else if (n.key === 'r') this.root = node;
    }
    for (const k of more) { const n = this.nodes.get(k); if (n && n.info.childMask) n.hierarchyPending = true; }
  }

  /** Nodes whose points are being fetched. */
  get loading(): number { let k = 0; for (const n of this.nodes.values()) if (n.state === NodeState.Loading) k++; return k; }
  get loadedCount(): number { let k = 0; for (const n of this.nodes.values()) if (n.loaded) k++; return k; }
}
