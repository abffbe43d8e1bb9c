/**
 * What the tools need of the viewer, in one place: its public API (pick, overlay, toScene / fromScene, flyTo,
 * getCamera, onCamera, invalidate, project) plus the animation-frame hook the labels follow.
 */
import type * as THREE from 'three';
import type { Vec3 } from '../api.ts';
import type { PickResult } from '../core/pick.ts';
import type { Viewer } from '../viewer.ts';

export type { PickResult };

export interface ToolHost {
  readonly viewer: Viewer;
  readonly container: HTMLElement;
  readonly canvas: HTMLCanvasElement;
  readonly overlay: THREE.Scene;
  pick(clientX: number, clientY: number): Promise<PickResult | null>;
  toScene(p: Vec3): THREE.Vector3;
  fromScene(v: THREE.Vector3): Vec3;
  /** CSS pixels in the page, and NDC depth (-1…1 in front of the camera). */
  project(p: Vec3): [number, number, number];
  invalidate(): void;
  flyTo(position: Vec3, target: Vec3): void;
  getCamera(): { position: Vec3; target: Vec3; fov: number };
  onCamera(cb: () => void): void;
  /** Every animation frame (labels follow the camera); returns the unsubscribe. */
  onFrame(cb: () => void): () => void;
  /** A dataset's coordinates (its CRS) in the workspace frame (reprojected when its CRS is another). */
  toFrame(dataset: string | undefined, p: Vec3): Vec3;
  /** The datasets shown (the first is the workspace's frame). */
  datasets(): string[];
  /** The data's extent in the workspace frame. */
  bounds(): { min: Vec3; max: Vec3 } | null;
}

export function toolHost(viewer: Viewer): ToolHost {
  const frameCbs = new Set<() => void>();
  const before = viewer.onFrame;
  viewer.onFrame = () => { before(); for (const f of frameCbs) f(); };
  return {
    viewer,
    container: viewer.container,
    canvas: viewer.renderer.domElement,
    overlay: viewer.overlay,
    pick: (x, y) => viewer.pick(x, y),
    toScene: (p) => viewer.toScene(p),
    fromScene: (v) => viewer.fromScene(v),
    project: (p) => viewer.project(p),
    invalidate: () => viewer.invalidate(),
    flyTo: (position, target) => viewer.flyTo(position, target),
    getCamera: () => ({ ...viewer.getCamera(), fov: viewer.camera.fov }),
    onCamera: (cb) => { viewer.onCamera(cb); },
    onFrame: (cb) => { frameCbs.add(cb); return () => frameCbs.delete(cb); },
    toFrame: (dataset, p) => viewer.datasets.find((d) => d.id === dataset)?.placement.toFrame(p) ?? p,
    datasets: () => viewer.datasets.map((d) => d.id),
    bounds() {
      // The union of the datasets' boxes in the workspace frame (reprojected where a dataset's CRS is another).
      const ds = viewer.datasets;
      if (!ds.length) return null;
      const min = [0, 1, 2].map((k) => Math.min(...ds.map((d) => d.box.min[k]))) as Vec3;
      const max = [0, 1, 2].map((k) => Math.max(...ds.map((d) => d.box.max[k]))) as Vec3;
      return { min, max };
    },
  };
}
