/**
 * The workspace's stored measurements, area annotations and selections drawn in the overlay, kept in step
 * with the element list (mine and, through the change stream, everyone else's: they appear, move and go
 * without a reload). Their labels are the AnnotationLayer's.
 */
import type { Vec3, WorkspaceElement } from '../api.ts';
import type { Elements } from './elements.ts';
import { frameVertices } from './frame.ts';
import { Sketch, type SketchStyle } from './graphics.ts';
import type { ToolHost } from './host.ts';
import type { MeasureSpec } from './spec.ts';

/** The outline of a box (min, max) as a closed ring at its bottom, for drawing. */
const boxRing = (min: Vec3, max: Vec3, z: number): Vec3[] => [[min[0], min[1], z], [max[0], min[1], z], [max[0], max[1], z], [min[0], max[1], z]];

export class DrawnElements {
  private sketches = new Map<string, { version: number; list: Sketch[] }>();

  constructor(private readonly host: ToolHost, private readonly elements: Elements, private readonly specs: Map<string, MeasureSpec>) {
    elements.layer.onElements(() => this.sync());
    this.sync();
  }

  /** How many elements are drawn (the test hook). */
  get count(): number { return this.sketches.size; }

  sync(): void {
    const now = new Map(this.elements.list().map((e) => [e.id, e]));
    for (const [id, s] of [...this.sketches]) {
      const e = now.get(id);
      if (e && e.version === s.version) continue;
      s.list.forEach((k) => k.dispose());
      this.sketches.delete(id);
    }
    for (const e of now.values()) {
      if (this.sketches.has(e.id)) continue;
      const list = this.shapes(e).map(([pts, style]) => { const k = new Sketch(this.host, style); k.set(pts); return k; });
      if (list.length) this.sketches.set(e.id, { version: e.version, list });
    }
  }

  private shapes(e: WorkspaceElement): [Vec3[], SketchStyle][] {
    const d = e.data as Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any
    if (e.kind === 'measurement') {
      const spec = this.specs.get(d.type);
      return spec ? [[frameVertices(this.host, e, this.specs), { color: '#4ad0ff', closed: spec.closed, fill: spec.fill }]] : [];
    }
    if (e.kind === 'annotation' && d.target?.type === 'area') return [[d.target.polygon, { color: '#ffd24a', closed: true, fill: true }]];
    if (e.kind === 'selection') {
      const style = { color: '#ff6ad5', closed: true, markers: false };
      if (d.polygon) return [[d.polygon, style]];
      if (d.box) return [[boxRing(d.box.min, d.box.max, d.box.min[2]), style], [boxRing(d.box.min, d.box.max, d.box.max[2]), style]];
    }
    return [];
  }
}
