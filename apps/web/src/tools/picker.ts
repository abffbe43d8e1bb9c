/**
 * The one vertex-picking interaction of every tool: a click (not a drag: the camera moves then) picks the
 * exact stored point under the cursor; double-click or Enter finishes; Esc cancels; Backspace or Ctrl+Z
 * removes the last vertex. A tool with a fixed number of vertices finishes when it has them.
 */
import type { PickResult, ToolHost } from './host.ts';

export interface PickerOptions {
  /** Vertices needed to finish. */
  min: number;
  /** Finish on its own at this many. */
  max?: number;
  onChange(vertices: PickResult[]): void;
  onFinish(vertices: PickResult[]): void;
  onCancel(): void;
  /** A click that hit no point (a line for the user). */
  onMiss?(): void;
}

const CLICK_PX = 5;

export class VertexPicker {
  readonly vertices: PickResult[] = [];
  private down: { x: number; y: number } | null = null;
  private active = false;
  private busy: Promise<void> = Promise.resolve();

  constructor(private readonly host: ToolHost, private readonly o: PickerOptions) {}

  start(): void {
    if (this.active) return;
    this.active = true;
    const c = this.host.canvas;
    c.addEventListener('pointerdown', this.onDown);
    c.addEventListener('pointerup', this.onUp);
    c.addEventListener('dblclick', this.onDbl);
    window.addEventListener('keydown', this.onKey);
    c.classList.add('vt-picking');
  }

  stop(): void {
    if (!this.active) return;
    this.active = false;
    const c = this.host.canvas;
    c.removeEventListener('pointerdown', this.onDown);
    c.removeEventListener('pointerup', this.onUp);
    c.removeEventListener('dblclick', this.onDbl);
    window.removeEventListener('keydown', this.onKey);
    c.classList.remove('vt-picking');
  }

  /** Pick at a screen position (a click does this; tests call it too). Resolves to the vertex, if any. */
  pickAt(x: number, y: number): Promise<PickResult | null> {
    const run = this.busy.then(async () => {
      const p = await this.host.pick(x, y);
      if (!this.active) return null;
      if (!p) { this.o.onMiss?.(); return null; }
      this.add(p);
      return p;
    });
    this.busy = run.then(() => undefined, () => undefined);
    return run;
  }

  add(p: PickResult): void {
    this.vertices.push(p);
    this.o.onChange(this.vertices.slice());
    if (this.o.max && this.vertices.length >= this.o.max) this.finish();
  }

  undo(): void {
    if (!this.vertices.length) return;
    this.vertices.pop();
    this.o.onChange(this.vertices.slice());
  }

  finish(): void {
    if (this.vertices.length < this.o.min) return;
    const v = this.vertices.splice(0);
    this.o.onFinish(v);
  }

  cancel(): void {
    this.vertices.length = 0;
    this.o.onCancel();
  }

  private onDown = (e: PointerEvent): void => {
    this.down = e.button === 0 ? { x: e.clientX, y: e.clientY } : null;
  };

  private onUp = (e: PointerEvent): void => {
    const d = this.down;
    this.down = null;
    if (!d || Math.hypot(e.clientX - d.x, e.clientY - d.y) > CLICK_PX) return;
    void this.pickAt(e.clientX, e.clientY);
  };

  private onDbl = (e: MouseEvent): void => {
    e.preventDefault();
    // The double-click's two clicks picked the same point twice: one vertex it is.
    void this.busy.then(() => {
      const v = this.vertices, n = v.length;
      if (n >= 2 && v[n - 1].node === v[n - 2].node && v[n - 1].index === v[n - 2].index && v[n - 1].dataset === v[n - 2].dataset) v.pop();
      this.finish();
    });
  };

  private onKey = (e: KeyboardEvent): void => {
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLTextAreaElement || document.querySelector('.vt-backdrop')) return;
    if (e.key === 'Escape') { e.preventDefault(); this.cancel(); }
    else if (e.key === 'Enter') { e.preventDefault(); void this.busy.then(() => this.finish()); }
    else if (e.key === 'Backspace' || (e.key === 'z' && (e.ctrlKey || e.metaKey))) { e.preventDefault(); this.undo(); }
  };
}
