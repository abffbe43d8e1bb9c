/**
 * A workspace's annotations and measurements over the point cloud: HTML labels pinned to their 3D anchor
 * (moved every frame, hidden behind the camera), text set as text (never HTML). Measurements show their
 * server-computed result.
 */
import type { WorkspaceElement, Vec3 } from './api.ts';

interface Pin { el: HTMLElement; at: Vec3; element: WorkspaceElement }

const fmt = (v: number, unit: string, digits = 2) => `${v.toLocaleString('en-US', { maximumFractionDigits: digits })} ${unit}`;

function centroid(pts: Vec3[]): Vec3 {
  const c: Vec3 = [0, 0, 0];
  for (const p of pts) { c[0] += p[0] / pts.length; c[1] += p[1] / pts.length; c[2] += p[2] / pts.length; }
  return c;
}

/** Where a label goes and what it says. */
export function labelOf(e: WorkspaceElement): { at: Vec3; title: string; detail: string; dataset?: string } | null {
  const d = e.data as Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any
  const r = (e.result ?? {}) as Record<string, number>;
  if (e.kind === 'annotation') {
    const at = d.target?.type === 'point' ? d.target.position : centroid(d.target?.polygon ?? []);
    return { at, title: String(d.title ?? ''), detail: String(d.text ?? '') };
  }
  if (e.kind !== 'measurement') return null;
  // Point, volume and profile name their dataset: their vertices (and the point's text) are in its CRS.
  const dataset = typeof d.dataset === 'string' ? d.dataset : undefined;
  if (d.type === 'point') return { at: d.position, title: d.name ?? 'Point', detail: d.position.map((v: number) => v.toFixed(3)).join(', '), dataset };
  if (d.type === 'height') return { at: d.points[1], title: d.name ?? 'Height difference', detail: r.heightDifference !== undefined ? fmt(r.heightDifference, 'm', 3) : '' };
  if (d.type === 'angle') return { at: d.points[1], title: d.name ?? 'Angle', detail: r.angleDeg !== undefined ? fmt(r.angleDeg, '°', 2) : '' };
  if (d.type === 'distance') return { at: d.points[d.points.length - 1], title: d.name ?? 'Distance', detail: r.length3d !== undefined ? fmt(r.length3d, 'm') : '' };
  if (d.type === 'area') return { at: centroid(d.polygon), title: d.name ?? 'Area', detail: r.areaXY !== undefined ? fmt(r.areaXY, 'm²') : '' };
  if (d.type === 'volume') return { at: centroid(d.polygon), title: d.name ?? 'Volume', detail: r.net !== undefined ? `${fmt(r.net, 'm³', 1)} (cut ${fmt(r.below, 'm³', 1)}, fill ${fmt(r.above, 'm³', 1)})` : '', dataset };
  if (d.type === 'profile') return { at: d.line[Math.floor(d.line.length / 2)], title: d.name ?? 'Profile', detail: r.length !== undefined ? `${fmt(r.length, 'm')}, ${r.points} points` : '', dataset };
  return null;
}

export class AnnotationLayer {
  readonly root: HTMLDivElement;
  private pins: Pin[] = [];

  constructor(container: HTMLElement, private readonly project: (p: Vec3) => [number, number, number]) {
    this.root = document.createElement('div');
    this.root.id = 'annotations';
    this.root.className = 'annotations';
    container.append(this.root);
  }

  /**
   * A dataset's coordinates in the workspace frame, where labels are pinned (the tools set the viewer's
   * placement; the same numbers until then, right for a single CRS).
   */
  toFrame: (dataset: string, p: Vec3) => Vec3 = (_d, p) => p;

  /** Every element, labelled or not (selections and saved views have no label). */
  private all: WorkspaceElement[] = [];

  set(elements: WorkspaceElement[]): void {
    this.all = elements.slice();
    this.root.replaceChildren();
    this.pins = [];
    for (const e of elements) {
      const l = labelOf(e);
      if (!l || !Array.isArray(l.at) || l.at.length !== 3) continue;
      const el = document.createElement('div');
      el.className = `annotation ${e.kind}`;
      el.dataset.id = e.id;
      const t = document.createElement('b');
      t.textContent = l.title;
      el.append(t);
      if (l.detail) {
        const s = document.createElement('span');
        s.textContent = l.detail;
        el.append(s);
      }
      this.root.append(el);
      this.pins.push({ el, at: l.dataset ? this.toFrame(l.dataset, l.at as Vec3) : (l.at as Vec3), element: e });
    }
  }

  /**
   * Apply one event of the workspace's stream (another user added, edited or deleted an element) or of this
   * tab's own writes (the stream brings the same again: applied once). An element never goes back to an older
   * version. Every event, presence included, goes to the `onEvent` listeners.
   */
  apply(e: { type: string; element?: WorkspaceElement }): void {
    for (const l of this.eventListeners) l(e);
    if (!e.element) return;
    const had = this.elements.find((x) => x.id === e.element!.id);
    if (e.type === 'element.created' || e.type === 'element.updated') {
      if (had && had.version >= e.element.version) return;
    } else if (e.type !== 'element.deleted' || !had) return;
    const list = this.elements.filter((x) => x.id !== e.element!.id);
    if (e.type !== 'element.deleted') list.push(e.element);
    this.set(list);
    for (const l of this.changeListeners) l();
  }

  private readonly changeListeners = new Set<() => void>();
  private readonly eventListeners = new Set<(e: { type: string; element?: WorkspaceElement }) => void>();

  /** Called after every change of the elements (the tools redraw their graphics and lists). */
  onElements(cb: () => void): () => void { this.changeListeners.add(cb); return () => this.changeListeners.delete(cb); }

  /** Called with every stream event (presence, …) before it is applied. */
  onEvent(cb: (e: { type: string; element?: WorkspaceElement } & Record<string, unknown>) => void): () => void {
    const f = cb as (e: { type: string; element?: WorkspaceElement }) => void;
    this.eventListeners.add(f);
    return () => this.eventListeners.delete(f);
  }

  get elements(): WorkspaceElement[] {
    return this.all.slice();
  }

  /** Every frame: follow the camera. */
  update(): void {
    for (const p of this.pins) {
      const [x, y, z] = this.project(p.at);
      const visible = z > -1 && z < 1;
      p.el.style.display = visible ? '' : 'none';
      if (visible) p.el.style.transform = `translate(${Math.round(x)}px, ${Math.round(y)}px)`;
    }
  }
}
