/** A measurement tool: pick vertices (the shared picker), draw them, save the measurement, show its result. */
import { localResult, type Elements } from './elements.ts';
import { Sketch } from './graphics.ts';
import type { ToolHost } from './host.ts';
import type { ResultPanel } from './panel.ts';
import { VertexPicker } from './picker.ts';
import type { MeasureSpec } from './spec.ts';
import type { Tool } from './tool.ts';

export class MeasureTool implements Tool {
  readonly id: string;
  readonly label: string;
  readonly hint: string;
  readonly options?: HTMLElement;
  readonly picker: VertexPicker;
  private readonly read?: () => Record<string, unknown>;
  private sketch: Sketch | null = null;
  /** The last save (tests wait for it). */
  last: Promise<unknown> = Promise.resolve();

  constructor(private readonly host: ToolHost, readonly spec: MeasureSpec, private readonly elements: Elements, private readonly panel: ResultPanel, private readonly onDone: () => void) {
    this.id = spec.id; this.label = spec.label; this.hint = spec.hint;
    const o = spec.options?.();
    this.options = o?.el; this.read = o?.read;
    this.picker = new VertexPicker(host, {
      min: spec.min, max: spec.max,
      onChange: (v) => this.preview(v),
      onFinish: (v) => { this.last = this.finish(v); },
      onCancel: () => { this.clear(); this.onDone(); },
      onMiss: () => this.panel.error('No point there: click on the point cloud.'),
    });
  }

  start(): void { this.picker.start(); }

  stop(): void { this.picker.stop(); this.picker.vertices.length = 0; this.clear(); }

  private draw(): Sketch {
    this.sketch ??= new Sketch(this.host, { closed: this.spec.closed, fill: this.spec.fill, color: '#4ad0ff' });
    return this.sketch;
  }

  private clear(): void { this.sketch?.dispose(); this.sketch = null; }

  /** The vertices so far, and (where this tab can compute it) the value so far at the last one. */
  private preview(v: import('./host.ts').PickResult[]): void {
    const s = this.draw();
    s.set(v.map((p) => p.scene));
    let text: string | null = null;
    if (v.length >= this.spec.min && this.spec.id !== 'volume' && this.spec.id !== 'profile') {
      try {
        const d = this.spec.data(v, this.read?.() ?? {}, { dataset: v[0].dataset });
        const row = this.spec.rows(d, localResult(d) as Record<string, unknown>)[0];
        if (row) text = `${row[0]}: ${row[1]}`;
      } catch { /* not measurable yet */ }
    }
    s.label(text ? [{ at: v[v.length - 1].scene, text }] : []);
  }

  private async finish(v: import('./host.ts').PickResult[]): Promise<void> {
    try {
      const data = this.spec.data(v, this.read?.() ?? {}, { dataset: v[0]?.dataset ?? null });
      const needsServer = this.spec.id === 'volume' || this.spec.id === 'profile';
      if (needsServer && !this.elements.shared) throw new Error(`The server computes ${this.spec.label.toLowerCase()}s from the stored points: open a workspace you may edit.`);
      const el = await this.elements.create('measurement', data);
      this.panel.show(this.spec, el, !this.elements.shared);
    } catch (e) {
      this.panel.error((e as Error).message ?? String(e));
    } finally {
      this.clear();
    }
  }
}
