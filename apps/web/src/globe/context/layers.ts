/**
 * The workspace's context layers on a Cesium viewer, kept equal to a list (`set`): a layer whose source did
 * not change is only shown, hidden or faded; a changed one is rebuilt; a hidden one is not loaded until it is
 * shown. Every failure becomes a per-layer status and one message (`notify("Layer <name>: …")`), and the
 * rest of the scene goes on.
 */
import { createHandle, sourceKey, type LayerHandle } from './handles.ts';
import type { ContextLayer, GlobeViewer, LayerStatus } from './types.ts';

interface Entry {
  layer: ContextLayer;
  key: string;
  handle: LayerHandle | null;
  loading: boolean;
  error?: string;
  /** The message was shown for this source (a layer that keeps failing tiles says so once). */
  told: boolean;
}

/**
 * How long `set` waits for loads (a server that never answers must not hold up whoever awaits it); the
 * loads go on afterwards and report when they end.
 */
const SET_WAIT_MS = 15_000;

export class ContextLayers {
  private readonly entries = new Map<string, Entry>();
  private readonly listeners = new Set<() => void>();
  private order: string[] = [];
  private destroyed = false;

  constructor(private readonly viewer: GlobeViewer, private readonly notify: (message: string) => void) {}

  /** Make the viewer show exactly these layers, in this order; resolves when they have loaded or failed. */
  async set(layers: ContextLayer[]): Promise<void> {
    if (this.destroyed) return;
    const want = new Map(layers.map((l) => [l.id, l]));
    for (const [id, e] of this.entries) {
      const next = want.get(id);
      if (!next || sourceKey(next) !== e.key) {
        e.handle?.destroy();
        this.entries.delete(id);
      }
    }
    const pending: Promise<void>[] = [];
    for (const l of layers) {
      let e = this.entries.get(l.id);
      if (!e) {
        e = { layer: l, key: sourceKey(l), handle: null, loading: false, told: false };
        this.entries.set(l.id, e);
      }
      e.layer = l;
      if (!e.handle && l.visible !== false) pending.push(this.load(e));
      e.handle?.apply(l);
    }
    this.order = layers.map((l) => l.id);
    this.raise();
    this.changed();
    if (pending.length) await Promise.race([Promise.all(pending), new Promise((r) => setTimeout(r, SET_WAIT_MS))]);
  }

  /** Per layer: whether it works, and what failed. */
  status(): LayerStatus[] {
    return this.order.flatMap((id) => {
      const e = this.entries.get(id);
      if (!e) return [];
      return [{ id, ok: !e.error, ...(e.error ? { error: e.error } : {}), ...(e.loading ? { loading: true } : {}) }];
    });
  }

  /** Called on every change of the list or of a status; returns what stops it. */
  onChange(cb: () => void): () => void {
    this.listeners.add(cb);
    return () => this.listeners.delete(cb);
  }

  destroy(): void {
    if (this.destroyed) return;
    this.destroyed = true;
    for (const e of this.entries.values()) e.handle?.destroy();
    this.entries.clear();
    this.order = [];
    this.listeners.clear();
  }

  private load(e: Entry): Promise<void> {
    e.loading = true;
    const fail = (what: string) => {
      if (this.entries.get(e.layer.id) !== e) return;
      e.error = what;
      if (!e.told) {
        e.told = true;
        this.notify(`Layer ${e.layer.name}: ${what}`);
      }
      this.changed();
    };
    const ok = () => {
      if (this.entries.get(e.layer.id) !== e || !e.error) return;
      e.error = undefined;
      this.changed();
    };
    e.handle = createHandle(this.viewer, e.layer, fail, ok);
    return e.handle.ready.then(() => {
      e.loading = false;
      if (this.entries.get(e.layer.id) === e) {
        e.handle?.apply(e.layer);
        this.raise();
        this.changed();
      }
    });
  }

  /** Imagery in the list's order: each raised to the top in turn, so the last is drawn over the others. */
  private raise(): void {
    if (this.viewer.isDestroyed()) return;
    for (const id of this.order) {
      const img = this.entries.get(id)?.handle?.imagery;
      if (img && this.viewer.imageryLayers.contains(img)) this.viewer.imageryLayers.raiseToTop(img);
    }
  }

  private changed(): void {
    // The globe draws on demand (requestRenderMode): a layer shown, faded or arrived needs a frame.
    if (!this.viewer.isDestroyed()) this.viewer.scene.requestRender();
    for (const l of this.listeners) {
      try { l(); } catch { /* a listener's failure is its own */ }
    }
  }
}
