/// <reference types="vite/client" />
/**
 * The workspace's context layers (external imagery, GeoJSON / KML, city models: globe/context, its own
 * module) on this globe: created when the globe opens on a workspace, set from its render configuration, and
 * their panel mounted in the globe's side panel. The module is found by Vite's glob import so that the globe
 * builds and runs (without context layers) where it is absent. The globe is a CesiumWidget (scene, camera,
 * imageryLayers, dataSources, entities: what a Viewer offers the layers; globe/cesium.ts).
 */
import {
  type CesiumWidget,
} from 'cesium';

interface WorkspaceLike { id: string; version: number; renderConfig: Record<string, unknown> }

/** The agreed interface of globe/context/index.ts (issue 15). */
interface ContextModule {
  ContextLayers: new (viewer: CesiumWidget, notify: (message: string) => void) => {
    set(layers: unknown[]): Promise<void>; status(): { id: string; ok: boolean; error?: string }[]; destroy(): void;
  };
  mountContextPanel(host: HTMLElement, ctx: { workspace: () => WorkspaceLike | null; canEdit: () => boolean; layers: InstanceType<ContextModule['ContextLayers']>; onSaved?: (ws: WorkspaceLike) => void }): () => void;
}

export interface ContextHost {
  /** The workspace shown (null: a single dataset), with its version and render configuration. */
  workspace(): WorkspaceLike | null;
  canEdit(): boolean;
  /** Where the context panel goes. */
  side: HTMLElement;
  /** The workspace was saved with new context layers (the app keeps the new version). */
  onSaved?(ws: WorkspaceLike): void;
}

const modules = import.meta.glob<ContextModule>('./context/index.ts');

/** Mounts the context layers of the workspace, if any; returns what undoes it. */
export async function mountContext(viewer: CesiumWidget, host: ContextHost, notify: (message: string) => void): Promise<() => void> {
  const ws = host.workspace();
  const load = modules['./context/index.ts'];
  if (!ws || !load) return () => {};
  try {
    const m = await load();
    const layers = new m.ContextLayers(viewer, notify);
    const list = Array.isArray(ws.renderConfig.contextLayers) ? ws.renderConfig.contextLayers : [];
    const unmount = m.mountContextPanel(host.side, { workspace: () => host.workspace(), canEdit: () => host.canEdit(), layers, onSaved: (w) => host.onSaved?.(w) });
    await layers.set(list);
    return () => { unmount(); layers.destroy(); };
  } catch (e) {
    notify(`The context layers could not be shown (${(e as Error).message})`);
    return () => {};
  }
}
