/**
 * Tool graphics in the viewer's overlay scene (drawn over the points, no depth test, so a measurement is never
 * hidden by the cloud it measures): vertex markers, lines, a polygon's outline and fill, and HTML labels that
 * follow their anchor every frame (text stays crisp and readable at any zoom, set as text, never HTML).
 */
import * as THREE from 'three';
import type { Vec3 } from '../api.ts';
import type { ToolHost } from './host.ts';

export interface SketchStyle { color?: string; closed?: boolean; fill?: boolean; markers?: boolean }

/** One drawn shape: a polyline or polygon through vertices (workspace frame), with its labels. */
export class Sketch {
  readonly group = new THREE.Group();
  private labels: { el: HTMLElement; at: Vec3 }[] = [];
  private readonly labelRoot: HTMLElement;
  private points: Vec3[] = [];
  private cursor: Vec3 | null = null;
  private readonly unfollow: () => void;

  constructor(private readonly host: ToolHost, private style: SketchStyle = {}) {
    this.group.renderOrder = 10;
    host.overlay.add(this.group);
    this.labelRoot = labelLayer(host);
    this.unfollow = host.onFrame(() => this.place());
  }

  /** The vertices, and optionally a rubber-band vertex under the cursor. */
  set(points: Vec3[], cursor: Vec3 | null = null): void {
    this.points = points;
    this.cursor = cursor;
    this.rebuild();
  }

  setStyle(s: SketchStyle): void { this.style = { ...this.style, ...s }; this.rebuild(); }

  /** Replace the labels: text at anchors. */
  label(items: { at: Vec3; text: string; className?: string }[]): void {
    for (const l of this.labels) l.el.remove();
    this.labels = items.map((i) => {
      const el = document.createElement('div');
      el.className = `vt-label ${i.className ?? ''}`;
      el.textContent = i.text;
      this.labelRoot.append(el);
      return { el, at: i.at };
    });
    this.place();
  }

  dispose(): void {
    this.unfollow();
    this.clearGroup();
    this.group.removeFromParent();
    for (const l of this.labels) l.el.remove();
    this.labels = [];
    this.host.invalidate();
  }

  private clearGroup(): void {
    for (const c of [...this.group.children]) {
      c.removeFromParent();
      const m = c as THREE.Mesh;
      m.geometry?.dispose();
      (m.material as THREE.Material | undefined)?.dispose();
    }
  }

  private rebuild(): void {
    this.clearGroup();
    const color = new THREE.Color(this.style.color ?? '#ffd24a');
    const all = this.cursor ? [...this.points, this.cursor] : this.points;
    const v = all.map((p) => this.host.toScene(p));
    if (v.length && this.style.markers !== false) {
      const g = new THREE.BufferGeometry().setFromPoints(this.points.map((p) => this.host.toScene(p)));
      this.group.add(new THREE.Points(g, new THREE.PointsMaterial({ color, size: 9, sizeAttenuation: false, depthTest: false, transparent: true })));
    }
    if (v.length >= 2) {
      const ring = this.style.closed && v.length >= 3 ? [...v, v[0]] : v;
      const g = new THREE.BufferGeometry().setFromPoints(ring);
      this.group.add(new THREE.Line(g, new THREE.LineBasicMaterial({ color, depthTest: false, transparent: true })));
    }
    if (this.style.fill && v.length >= 3) {
      // A fan from the first vertex: right for the convex and mildly concave outlines drawn by hand.
      const pos: number[] = [];
      for (let i = 1; i + 1 < v.length; i++) pos.push(...v[0].toArray(), ...v[i].toArray(), ...v[i + 1].toArray());
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.Float32BufferAttribute(pos, 3));
      this.group.add(new THREE.Mesh(g, new THREE.MeshBasicMaterial({ color, transparent: true, opacity: 0.18, side: THREE.DoubleSide, depthTest: false, depthWrite: false })));
    }
    this.host.invalidate();
  }

  private place(): void {
    for (const l of this.labels) {
      const [x, y, z] = this.host.project(l.at);
      const r = this.host.container.getBoundingClientRect();
      const visible = z > -1 && z < 1;
      l.el.style.display = visible ? '' : 'none';
      if (visible) l.el.style.transform = `translate(${Math.round(x - r.left)}px, ${Math.round(y - r.top)}px)`;
    }
  }
}

/** The one layer of tool labels over the canvas. */
function labelLayer(host: ToolHost): HTMLElement {
  let root = host.container.querySelector<HTMLElement>('.vt-labels');
  if (!root) {
    root = document.createElement('div');
    root.className = 'vt-labels';
    host.container.append(root);
  }
  return root;
}

export const mid = (a: Vec3, b: Vec3): Vec3 => [(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, (a[2] + b[2]) / 2];
export const centroid = (pts: Vec3[]): Vec3 => pts.reduce<Vec3>((c, p) => [c[0] + p[0] / pts.length, c[1] + p[1] / pts.length, c[2] + p[2] / pts.length], [0, 0, 0]);
