/**
 * Annotations: on a picked point or a drawn area, a title and a text (shown as text, never HTML) and the
 * camera they were made from (fly-to goes back there); edit, move (pick again) and delete them.
 */
import type { Vec3, WorkspaceElement } from '../api.ts';
import { openDialog } from '../app/dialog.ts';
import { field, h } from '../app/dom.ts';
import type { Elements } from './elements.ts';
import { Sketch } from './graphics.ts';
import type { PickResult, ToolHost } from './host.ts';
import { VertexPicker } from './picker.ts';
import type { Tool } from './tool.ts';

type Target = { type: 'point'; position: Vec3 } | { type: 'area'; polygon: Vec3[] };
export interface AnnotationData { title: string; text: string; target: Target; camera?: { position: Vec3; target: Vec3; fov?: number } }

/** Ask for a title and text; null when the user cancels. */
export function askText(title: string, initial: { title: string; text: string }): Promise<{ title: string; text: string } | null> {
  return new Promise((resolve) => {
    const t = h('input', { type: 'text', id: 'annotation-title', value: initial.title, maxLength: 200 });
    const x = h('textarea', { id: 'annotation-text', value: initial.text, rows: 4, maxLength: 20_000 });
    let out: { title: string; text: string } | null = null;
    openDialog({
      title, body: h('div', {}, field('Title', t), field('Text', x)), id: 'annotation-dialog',
      onClose: () => resolve(out),
      actions: [
        { label: 'Cancel' },
        { label: 'Save', primary: true, id: 'annotation-save', run: () => {
          if (!t.value.trim()) throw new Error('Title: a title is needed');
          out = { title: t.value.trim(), text: x.value };
        } },
      ],
    });
  });
}

const cameraNow = (host: ToolHost) => {
  const c = host.getCamera();
  return { position: c.position, target: c.target, fov: Math.min(179, Math.max(1, c.fov)) };
};

/** Pick the target of an annotation: one point, or an area's corners. */
export class AnnotateTool implements Tool {
  readonly id: string;
  readonly label: string;
  readonly hint: string;
  readonly picker: VertexPicker;
  private sketch: Sketch | null = null;
  last: Promise<unknown> = Promise.resolve();

  constructor(private readonly host: ToolHost, private readonly elements: Elements, readonly area: boolean, onError: (t: string) => void, private readonly onDone: () => void) {
    this.id = area ? 'annotate-area' : 'annotate';
    this.label = area ? 'Note area' : 'Note';
    this.hint = area ? 'Click the corners of the area; double-click or Enter to finish.' : 'Click the point to annotate.';
    this.picker = new VertexPicker(host, {
      min: area ? 3 : 1, max: area ? undefined : 1,
      onChange: (v) => { this.sketch ??= new Sketch(host, { color: '#ffd24a', closed: true, fill: true }); this.sketch.set(v.map((p) => p.scene)); },
      onFinish: (v) => { this.last = this.finish(v).catch((e: Error) => onError(e.message)); },
      onCancel: () => { this.clear(); this.onDone(); },
      onMiss: () => onError('No point there: click on the point cloud.'),
    });
  }

  start(): void { this.picker.start(); }
  stop(): void { this.picker.stop(); this.clear(); }
  private clear(): void { this.sketch?.dispose(); this.sketch = null; }

  private async finish(v: PickResult[]): Promise<void> {
    try {
      const text = await askText('New annotation', { title: '', text: '' });
      if (!text) return;
      const target: Target = this.area ? { type: 'area', polygon: v.map((p) => p.scene) } : { type: 'point', position: v[0].scene };
      await this.elements.create('annotation', { ...text, target, camera: cameraNow(this.host) });
    } finally { this.clear(); }
  }
}

export async function editAnnotation(elements: Elements, el: WorkspaceElement): Promise<void> {
  const d = el.data as AnnotationData;
  const text = await askText('Edit annotation', { title: d.title, text: d.text ?? '' });
  if (text) await elements.update(el, { ...d, ...text });
}

/** Move an annotation: pick its point (or area) again; Esc keeps it where it was. */
export function moveAnnotation(host: ToolHost, elements: Elements, el: WorkspaceElement, onHint: (t: string | null) => void): Promise<void> {
  const d = el.data as AnnotationData;
  const area = d.target.type === 'area';
  onHint(area ? 'Click the new corners; double-click or Enter to finish; Esc cancels.' : 'Click the new place of the annotation; Esc cancels.');
  return new Promise((resolve, reject) => {
    const sketch = new Sketch(host, { color: '#ffd24a', closed: true, fill: true });
    const done = () => { picker.stop(); sketch.dispose(); onHint(null); };
    const picker = new VertexPicker(host, {
      min: area ? 3 : 1, max: area ? undefined : 1,
      onChange: (v) => sketch.set(v.map((p) => p.scene)),
      onCancel: () => { done(); resolve(); },
      onFinish: (v) => {
        done();
        const target: Target = area ? { type: 'area', polygon: v.map((p) => p.scene) } : { type: 'point', position: v[0].scene };
        elements.update(el, { ...d, target, camera: cameraNow(host) }).then(() => resolve(), reject);
      },
    });
    picker.start();
  });
}
