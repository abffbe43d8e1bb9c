/** Small DOM helpers of the app shell: elements built from properties (text always as textContent) and number formats. */

/** Element properties, plus `dataset`, `style` (CSS text) and `attrs` (attributes such as role or aria-*, set as attributes). */
type Props<K extends keyof HTMLElementTagNameMap> = Partial<Omit<HTMLElementTagNameMap[K], 'style' | 'dataset'>> & { dataset?: Record<string, string>; style?: string; attrs?: Record<string, string> };

export function h<K extends keyof HTMLElementTagNameMap>(tag: K, props: Props<K> = {}, ...kids: (Node | string | null | undefined | false)[]): HTMLElementTagNameMap[K] {
  const e = document.createElement(tag);
  const { dataset, style, attrs, ...rest } = props;
  Object.assign(e, rest);
  if (style) e.setAttribute('style', style);
  for (const [k, v] of Object.entries(attrs ?? {})) e.setAttribute(k, v);
  if (dataset) Object.assign(e.dataset, dataset);
  for (const k of kids) if (k !== null && k !== undefined && k !== false) e.append(k);
  return e;
}

/** A labelled form field: the label wraps the control, so clicking the text focuses it. */
export function field(label: string, control: HTMLElement, hint?: string): HTMLLabelElement {
  return h('label', { className: 'vt-field' }, h('span', { textContent: label }), control, hint ? h('small', { textContent: hint }) : null);
}

export function button(text: string, onclick: (ev: MouseEvent) => void, props: Props<'button'> = {}): HTMLButtonElement {
  const b = h('button', { type: 'button', textContent: text, ...props });
  b.onclick = onclick;
  return b;
}

export function bytes(n: number | null | undefined): string {
  if (n === null || n === undefined || !Number.isFinite(n)) return '–';
  const u = ['B', 'KB', 'MB', 'GB', 'TB'];
  let i = 0, v = n;
  while (v >= 1000 && i < u.length - 1) { v /= 1000; i++; }
  return `${v.toLocaleString('en-US', { maximumFractionDigits: v < 10 && i ? 1 : 0 })} ${u[i]}`;
}

export function count(n: number | null | undefined): string {
  if (n === null || n === undefined || !Number.isFinite(n)) return '–';
  if (n >= 1e9) return `${(n / 1e9).toFixed(1)} G`;
  if (n >= 1e6) return `${(n / 1e6).toFixed(1)} M`;
  if (n >= 1e4) return `${Math.round(n / 1e3)} k`;
  return n.toLocaleString('en-US');
}

export function area(m2: number | null | undefined): string {
  if (m2 === null || m2 === undefined || !Number.isFinite(m2)) return '–';
  return m2 >= 1e6 ? `${(m2 / 1e6).toLocaleString('en-US', { maximumFractionDigits: 2 })} km²` : `${Math.round(m2).toLocaleString('en-US')} m²`;
}

export function duration(s: number | null | undefined): string {
  if (s === null || s === undefined || !Number.isFinite(s)) return '–';
  if (s < 60) return `${Math.max(0, Math.round(s))} s`;
  if (s < 3600) return `${Math.floor(s / 60)} min ${Math.round(s % 60)} s`;
  return `${Math.floor(s / 3600)} h ${Math.round((s % 3600) / 60)} min`;
}
