/**
 * Selection: a box (drag a rectangle on screen: its corners' rays meet the plane at the height of the point
 * under its centre, and the box spans the data's heights), a lasso (picked vertices, extruded vertically), a
 * class list or an attribute range. Box and lasso are drawn in the overlay; classes and ranges highlight by
 * the viewer's own filters (hidden classes, the attribute range clip). The selection exports as LAS / LAZ
 * through GET /api/datasets/:id/export, a plain download link: the session cookie goes along by itself, and on
 * a share link the token rides in `share=` (a link cannot send the X-Vantage-Share header). Box and lasso are
 * kept in the workspace frame; the link names them in the exported dataset's CRS (crs.ts), where the server
 * reads its points.
 */
import * as THREE from 'three';
import { ASPRS_CLASS_NAMES } from '@vantage/las/classes';
import type { Vec3 } from '../api.ts';
import { button, field, h } from '../app/dom.ts';
import type { Elements } from './elements.ts';
import { inverseOf, SAME_CRS, type Inverse } from './crs.ts';
import { exportUrl, type Selection } from './export-url.ts';
import { Sketch } from './graphics.ts';
import type { ToolHost } from './host.ts';
import { VertexPicker } from './picker.ts';
import type { Tool } from './tool.ts';

export { exportUrl, type Selection };

export class SelectTool implements Tool {
  readonly id = 'select';
  readonly label = 'Select';
  readonly hint = 'Box: drag a rectangle. Lasso: click the outline, double-click or Enter. Or choose classes / a range below.';
  readonly options: HTMLElement;
  current: Selection | null = null;
  private mode: 'box' | 'lasso' = 'box';
  private readonly sketches: Sketch[] = [];
  private readonly lasso: VertexPicker;
  private readonly out = h('div', { className: 'vt-select-out', id: 'selection-out' });
  private drag: { x0: number; y0: number; el: HTMLElement } | null = null;
  private active = false;
  private before: { hidden: number[]; style: string; attribute: string; valueRange: [number, number] | null; clip: boolean } | null = null;

  constructor(private readonly host: ToolHost, private readonly elements: Elements) {
    const modes = h('select', { id: 'select-mode' }, h('option', { value: 'box', textContent: 'box' }), h('option', { value: 'lasso', textContent: 'lasso' }));
    modes.onchange = () => this.setMode(modes.value as 'box' | 'lasso');
    const classes = h('input', { type: 'text', id: 'select-classes', placeholder: 'e.g. 2,6' });
    classes.title = Object.entries(ASPRS_CLASS_NAMES).map(([k, v]) => `${k} ${v}`).join('\n');
    const attr = h('input', { type: 'text', id: 'select-attr', placeholder: 'attribute (z, intensity…)', value: 'z' });
    const lo = h('input', { type: 'number', id: 'select-min', step: 'any', placeholder: 'min' });
    const hi = h('input', { type: 'number', id: 'select-max', step: 'any', placeholder: 'max' });
    this.options = h('div', { className: 'vt-select-opts' },
      field('Shape', modes),
      h('div', { className: 'vt-row' }, field('Classes', classes), button('Select', () => this.byClasses(classes.value), { id: 'select-by-classes' })),
      h('div', { className: 'vt-row' }, attr, lo, hi, button('Select', () => this.byRange(attr.value.trim(), Number(lo.value), Number(hi.value)), { id: 'select-by-range' })),
      this.out);
    this.lasso = new VertexPicker(host, {
      min: 3,
      onChange: (v) => this.sketch(0).set(v.map((p) => p.scene)),
      onFinish: (v) => { const [z0, z1] = this.zExtent(); this.set({ polygon: v.map((p) => [p.scene[0], p.scene[1], z0] as Vec3), box: { min: [0, 0, z0], max: [0, 0, z1] } }, v[0].dataset); },
      onCancel: () => this.clear(),
    });
  }

  start(): void {
    this.active = true;
    this.setMode(this.mode);
  }

  stop(): void {
    this.active = false;
    this.lasso.stop();
    this.host.container.removeEventListener('pointerdown', this.onDown, true);
    this.clear();
  }

  setMode(m: 'box' | 'lasso'): void {
    this.mode = m;
    if (!this.active) return;
    this.host.container.removeEventListener('pointerdown', this.onDown, true);
    this.lasso.stop();
    if (m === 'lasso') this.lasso.start();
    else this.host.container.addEventListener('pointerdown', this.onDown, true);
  }

  /** Select a screen rectangle (the drag does this; tests call it). */
  async box(x0: number, y0: number, x1: number, y1: number): Promise<Selection | null> {
    const r = this.host.canvas.getBoundingClientRect();
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const hit = await this.host.pick(cx, cy);
    const [z0, z1] = this.zExtent();
    const zPlane = hit ? hit.scene[2] : (z0 + z1) / 2;
    const plane = new THREE.Plane(new THREE.Vector3(0, 0, 1), -this.host.toScene([0, 0, zPlane]).z);
    const cam = this.host.viewer.camera;
    const ray = new THREE.Raycaster();
    const xs: number[] = [], ys: number[] = [];
    for (const [x, y] of [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]) {
      ray.setFromCamera(new THREE.Vector2(((x - r.left) / r.width) * 2 - 1, 1 - ((y - r.top) / r.height) * 2), cam);
      const p = ray.ray.intersectPlane(plane, new THREE.Vector3());
      if (!p) return this.fail('Part of the rectangle is above the horizon: look down at the data to select with a box.');
      const w = this.host.fromScene(p);
      xs.push(w[0]); ys.push(w[1]);
    }
    return this.set({ box: { min: [Math.min(...xs), Math.min(...ys), z0], max: [Math.max(...xs), Math.max(...ys), z1] } }, hit?.dataset);
  }

  byClasses(text: string): Selection | null {
    const classes = text.split(/[\s,]+/).filter(Boolean).map(Number);
    if (!classes.length || classes.some((c) => !Number.isInteger(c) || c < 0 || c > 255)) return this.fail('Classes: list class numbers 0-255, e.g. 2,6');
    const sel = this.set({ classes }, undefined);
    // Highlight: every other class hidden.
    this.remember();
    this.host.viewer.update({ hidden: Array.from({ length: 256 }, (_, i) => i).filter((i) => !classes.includes(i)) });
    return sel;
  }

  byRange(attribute: string, min: number, max: number): Selection | null {
    if (!attribute) return this.fail('Range: name an attribute');
    if (!Number.isFinite(min) || !Number.isFinite(max) || min > max) return this.fail('Range: enter a minimum not above the maximum');
    const sel = this.set({ range: { attribute, min, max } }, undefined);
    this.remember();
    // z has no attribute column: its box (drawn) is the highlight; other attributes clip to the range.
    if (attribute !== 'z') this.host.viewer.update({ style: 'attribute', attribute, valueRange: [min, max], clip: true });
    return sel;
  }

  /** Save the selection as a workspace element. */
  async save(name: string): Promise<void> {
    if (!this.current) throw new Error('Select something first');
    const { range: _r, ...rest } = this.current;
    await this.elements.create('selection', { ...rest, name });
  }

  private set(part: Partial<Selection>, dataset: string | undefined): Selection {
    this.clearDrawn();
    const ds = dataset ?? this.host.datasets()[0];
    const s: Selection = { name: 'Selection', dataset: ds, ...part };
    if (s.polygon && s.box) s.box = { min: [Math.min(...s.polygon.map((p) => p[0])), Math.min(...s.polygon.map((p) => p[1])), s.box.min[2]], max: [Math.max(...s.polygon.map((p) => p[0])), Math.max(...s.polygon.map((p) => p[1])), s.box.max[2]] };
    this.current = s;
    if (s.polygon) {
      this.sketch(0).set(s.polygon.map((p) => [p[0], p[1], s.box!.min[2]]));
      this.sketch(1).set(s.polygon.map((p) => [p[0], p[1], s.box!.max[2]]));
    } else if (s.box) {
      const { min, max } = s.box;
      const ring = (z: number): Vec3[] => [[min[0], min[1], z], [max[0], min[1], z], [max[0], max[1], z], [min[0], max[1], z]];
      this.sketch(0).set(ring(min[2])); this.sketch(1).set(ring(max[2]));
    }
    this.renderOut();
    return s;
  }

  private renderOut(): void {
    const s = this.current;
    if (!s) { this.out.replaceChildren(); return; }
    const inv = this.inverse(s.dataset);
    const link = (f: 'las' | 'laz') => {
      const url = exportUrl(s, f, inv);
      return h('a', { href: url, download: `${s.dataset}-selection.${f}`, id: `export-${f}`, className: 'vt-link', textContent: `Export ${f.toUpperCase()}` });
    };
    const what = s.polygon ? `lasso of ${s.polygon.length} vertices` : s.box ? 'box' : s.classes ? `classes ${s.classes.join(', ')}` : `${s.range!.attribute} ${s.range!.min}…${s.range!.max}`;
    const name = h('input', { type: 'text', id: 'selection-name', value: 'Selection', maxLength: 200 });
    const save = h('div', { className: 'vt-row' }, name, button('Save', () => { void this.save(name.value.trim() || 'Selection').catch((e: Error) => this.fail(e.message)); }, { id: 'selection-save' }));
    this.out.replaceChildren(h('p', { textContent: `Selected: ${what} in ${s.dataset}` }), link('las'), ' ', link('laz'),
      ...(this.elements.shared ? [save] : []), button('Clear', () => this.clear(), { id: 'selection-clear' }));
  }

  /** The way from the workspace frame to a dataset's CRS (export areas are read in it). */
  private inverse(dataset: string): Inverse {
    const d = this.host.viewer.datasets.find((x) => x.id === dataset);
    if (!d) return SAME_CRS;
    const c = [0, 1, 2].map((k) => (d.info.min[k] + d.info.max[k]) / 2) as Vec3;
    return inverseOf(d.placement, c);
  }

  private fail(text: string): null {
    this.out.replaceChildren(h('p', { className: 'vt-error', role: 'alert', textContent: text }));
    return null;
  }

  private zExtent(): [number, number] {
    const b = this.host.bounds();
    return b ? [b.min[2], b.max[2]] : [-1e4, 1e4];
  }

  private sketch(i: number): Sketch {
    while (this.sketches.length <= i) this.sketches.push(new Sketch(this.host, { color: '#ff6ad5', closed: true, fill: true, markers: this.mode === 'lasso' }));
    return this.sketches[i];
  }

  private remember(): void {
    const v = this.host.viewer.view;
    this.before ??= { hidden: v.hidden.slice(), style: v.style, attribute: v.attribute, valueRange: v.valueRange, clip: v.clip };
  }

  private clearDrawn(): void {
    for (const s of this.sketches.splice(0)) s.dispose();
    if (this.before) { this.host.viewer.update(this.before as never); this.before = null; }
  }

  private clear(): void {
    this.clearDrawn();
    this.current = null;
    this.renderOut();
  }

  private onDown = (e: PointerEvent): void => {
    if (e.button !== 0 || e.target !== this.host.canvas) return;
    // The rectangle, not the camera: the orbit controls never see this drag.
    e.stopPropagation();
    e.preventDefault();
    const el = h('div', { className: 'vt-rubber', id: 'select-rubber' });
    this.host.container.append(el);
    this.drag = { x0: e.clientX, y0: e.clientY, el };
    window.addEventListener('pointermove', this.onMove);
    window.addEventListener('pointerup', this.onUp, { once: true });
  };

  private onMove = (e: PointerEvent): void => {
    const d = this.drag; if (!d) return;
    const r = this.host.container.getBoundingClientRect();
    Object.assign(d.el.style, { left: `${Math.min(d.x0, e.clientX) - r.left}px`, top: `${Math.min(d.y0, e.clientY) - r.top}px`, width: `${Math.abs(e.clientX - d.x0)}px`, height: `${Math.abs(e.clientY - d.y0)}px` });
  };

  private onUp = (e: PointerEvent): void => {
    const d = this.drag; this.drag = null;
    window.removeEventListener('pointermove', this.onMove);
    if (!d) return;
    d.el.remove();
    if (Math.abs(e.clientX - d.x0) < 4 || Math.abs(e.clientY - d.y0) < 4) return;
    void this.box(d.x0, d.y0, e.clientX, e.clientY);
  };
}
