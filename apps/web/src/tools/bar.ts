/**
 * The tools bar: a button per tool (one active at a time, Esc or a second click stops it), its options and a
 * hint line. On a phone (≤ 600 px, tools.css) it folds behind one thumb-sized "Tools" button, folded at first:
 * eleven buttons would take the bottom of a small view.
 */
import { button, h } from '../app/dom.ts';
import type { Tool } from './tool.ts';

export class ToolBar {
  readonly root = h('nav', { className: 'vt-toolbar', id: 'toolbar' });
  private readonly opts = h('div', { className: 'vt-tool-opts' });
  private readonly hintEl = h('p', { className: 'vt-hint', id: 'tool-hint' });
  private readonly buttons = new Map<string, HTMLButtonElement>();
  /** Unfolds the bar on a phone (hidden by tools.css on wider screens); says the active tool while folded. */
  readonly toggleButton = button('Tools', () => this.fold(this.root.dataset.folded !== 'true'), { id: 'tools-toggle', className: 'vt-tools-toggle' });
  active: Tool | null = null;

  constructor(container: HTMLElement, readonly tools: Tool[], extra: HTMLElement[] = []) {
    this.root.setAttribute('aria-label', 'Tools');
    const row = h('div', { className: 'vt-tool-row' });
    for (const t of tools) {
      const b = button(t.label, () => this.toggle(t), { id: `tool-${t.id}`, title: t.hint });
      b.setAttribute('aria-pressed', 'false');
      this.buttons.set(t.id, b);
      row.append(b);
    }
    row.append(...extra);
    this.toggleButton.setAttribute('aria-controls', 'toolbar');
    this.root.append(this.toggleButton, row, this.opts, this.hintEl);
    this.fold(true);
    container.append(this.root);
  }

  /** Folded: only the Tools button shows (on a phone; wider screens always show the bar). */
  fold(folded: boolean): void {
    this.root.dataset.folded = String(folded);
    this.toggleButton.setAttribute('aria-expanded', String(!folded));
    this.label();
  }

  private label(): void {
    const a = this.active;
    this.toggleButton.textContent = a && this.root.dataset.folded === 'true' ? `Tools · ${a.label}` : 'Tools';
  }

  toggle(t: Tool): void {
    if (this.active === t) this.stop();
    else this.use(t.id);
  }

  use(id: string): Tool {
    const t = this.tools.find((x) => x.id === id);
    if (!t) throw new Error(`no tool ${id}`);
    this.stop();
    this.active = t;
    this.buttons.get(id)!.setAttribute('aria-pressed', 'true');
    this.opts.replaceChildren(...(t.options ? [t.options] : []));
    this.hint(t.hint);
    t.start();
    this.label();
    return t;
  }

  stop(): void {
    const t = this.active;
    if (!t) return;
    this.active = null;
    t.stop();
    this.buttons.get(t.id)?.setAttribute('aria-pressed', 'false');
    this.opts.replaceChildren();
    this.hint(null);
    this.label();
  }

  hint(text: string | null): void { this.hintEl.textContent = text ?? ''; this.hintEl.hidden = !text; }
}
