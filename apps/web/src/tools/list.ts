/**
 * The list panel: the workspace's annotations and measurements (mine and everyone's, live), each with fly-to
 * (the annotation's own camera, else a view framing it), and edit / move / delete where I may edit.
 */
import type { Vec3, WorkspaceElement } from '../api.ts';
import { labelOf } from '../annotations.ts';
import { toast } from '../app/dialog.ts';
import { button, h } from '../app/dom.ts';
import { editAnnotation, moveAnnotation, type AnnotationData } from './annotate.ts';
import type { Elements } from './elements.ts';
import { frameVertices } from './frame.ts';
import { centroid } from './graphics.ts';
import type { ToolHost } from './host.ts';
import type { ResultPanel } from './panel.ts';
import type { MeasureSpec } from './spec.ts';

/** A camera for an element: its own (annotations keep the one they were made from), else one framing it. */
export function cameraFor(host: ToolHost, e: WorkspaceElement, specs: Map<string, MeasureSpec>): { position: Vec3; target: Vec3 } | null {
  const cam = (e.data as AnnotationData).camera;
  if (e.kind === 'annotation' && cam) return { position: cam.position, target: cam.target };
  const pts = frameVertices(host, e, specs);
  if (!pts.length) return null;
  const c = centroid(pts);
  const r = Math.max(10, ...pts.map((p) => Math.hypot(p[0] - c[0], p[1] - c[1], p[2] - c[2])));
  return { position: [c[0], c[1] - r * 1.6, c[2] + r * 1.6], target: c };
}

export class ElementList {
  readonly root = h('section', { className: 'vt-list', id: 'element-list' });
  private hintFn: (t: string | null) => void = () => {};
  /** How many annotations and measurements it lists now (an empty list starts folded: tools/index.ts). */
  size = 0;

  constructor(private readonly host: ToolHost, private readonly elements: Elements, private readonly specs: Map<string, MeasureSpec>, private readonly panel: ResultPanel) {
    elements.layer.onElements(() => this.render());
    this.render();
  }

  onHint(f: (t: string | null) => void): void { this.hintFn = f; }

  render(): void {
    const items = this.elements.list().filter((e) => e.kind === 'annotation' || e.kind === 'measurement');
    this.size = items.length;
    const canEdit = this.elements.shared || !this.elements.workspace;
    const rows = items.map((e) => {
      const l = labelOf(e);
      const title = l?.title || (e.data as { title?: string }).title || e.kind;
      const row = h('li', { className: `vt-item vt-kind-${e.kind}`, dataset: { id: e.id } },
        h('span', { className: 'vt-item-title', textContent: title }),
        l?.detail ? h('small', { textContent: l.detail }) : null);
      const acts = h('span', { className: 'vt-item-acts' });
      acts.append(button('Go', () => this.flyTo(e), { title: 'Fly to', className: 'vt-go' }));
      if (e.kind === 'measurement') {
        const spec = this.specs.get((e.data as { type: string }).type);
        if (spec) acts.append(button('Show', () => this.panel.show(spec, this.elements.get(e.id) ?? e, !this.elements.shared), { className: 'vt-show' }));
      }
      // This tab's own (a view-only user's, or without a workspace) are always theirs to change.
      const editable = canEdit || e.id.startsWith('local');
      if (editable && e.kind === 'annotation') {
        acts.append(button('Edit', () => this.run(() => editAnnotation(this.elements, this.elements.get(e.id) ?? e)), { className: 'vt-edit' }));
        acts.append(button('Move', () => this.run(() => moveAnnotation(this.host, this.elements, this.elements.get(e.id) ?? e, this.hintFn)), { className: 'vt-move' }));
      }
      if (editable) acts.append(button('Delete', () => this.run(() => this.elements.remove(this.elements.get(e.id) ?? e)), { className: 'vt-delete' }));
      row.append(acts);
      return row;
    });
    this.root.replaceChildren(h('h4', { textContent: `Annotations and measurements (${items.length})` }),
      rows.length ? h('ul', {}, ...rows) : h('p', { className: 'vt-empty', textContent: 'None yet.' }));
  }

  flyTo(e: WorkspaceElement): void {
    const c = cameraFor(this.host, e, this.specs);
    if (c) this.host.flyTo(c.position, c.target);
  }

  private run(f: () => Promise<unknown>): void {
    f().catch((err: Error) => toast(err.message ?? String(err), 'error'));
  }
}
