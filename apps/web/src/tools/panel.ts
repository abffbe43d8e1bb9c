/** The results panel: the last measurement's values, its CSV export and (profiles) its chart. */
import type { WorkspaceElement } from '../api.ts';
import { button, h } from '../app/dom.ts';
import { download, toCsv } from './csv.ts';
import type { MeasureSpec } from './spec.ts';

export class ResultPanel {
  readonly root = h('section', { className: 'vt-results', id: 'measure-result' });
  /** What is shown: for the test hook and the CSV button. */
  shown: { spec: MeasureSpec; element: WorkspaceElement } | null = null;

  constructor(container: HTMLElement) {
    this.root.hidden = true;
    this.root.setAttribute('aria-live', 'polite');
    container.append(this.root);
  }

  show(spec: MeasureSpec, element: WorkspaceElement, local: boolean): void {
    this.shown = { spec, element };
    const d = element.data as Record<string, unknown>, r = (element.result ?? {}) as Record<string, unknown>;
    const table = h('table', {}, ...spec.rows(d, r).map(([k, v]) => h('tr', {}, h('th', { textContent: k }), h('td', { textContent: v }))));
    this.root.replaceChildren(
      h('div', { className: 'vt-results-head' },
        h('b', { textContent: spec.label }),
        h('small', { textContent: local ? 'only in this tab' : 'saved in the workspace' }),
        button('CSV', () => this.csv(), { id: 'measure-csv', title: 'Download as CSV' }),
        button('×', () => this.hide(), { title: 'Close', className: 'vt-x' })),
      table);
    spec.render?.(this.root, d, r);
    this.root.hidden = false;
  }

  /** The CSV text of what is shown. */
  csvText(): string | null {
    if (!this.shown) return null;
    const { spec, element } = this.shown;
    return toCsv(spec.csv(element.data as Record<string, unknown>, (element.result ?? {}) as Record<string, unknown>));
  }

  csv(): void {
    const t = this.csvText();
    if (t && this.shown) download(`${this.shown.spec.id}-${this.shown.element.id}.csv`, t);
  }

  error(text: string): void {
    this.shown = null;
    this.root.replaceChildren(h('p', { className: 'vt-error', role: 'alert', textContent: text }), button('×', () => this.hide(), { title: 'Close', className: 'vt-x' }));
    this.root.hidden = false;
  }

  hide(): void { this.root.hidden = true; this.shown = null; }
}
