/**
 * A form from an OGC process description: one control per input, by its JSON schema (enum → select, boolean →
 * checkbox, number/integer → number field with its bounds, string → text, anything else → JSON text), its
 * default filled in and its description as the hint. Inputs are grouped by node (`node.option`).
 *
 * A stored dataset instead of files: a node with a twin type takes the twin's options (docs/api.md,
 * Processes), so `read.dataset` makes a LAS reader read a stored dataset and `write.layer` makes a LAS writer
 * store a layer into it. Those nodes show only the options of the store type (`vantage:nodeType` of each
 * input): the file type's (`read.path`, `write.compress`, …) would be refused beside them. The `store` options
 * are left out too: the server puts its own store there.
 */
import { field, h } from './dom.ts';

export interface ProcessInput {
  title?: string; description?: string; schema: Record<string, unknown>; minOccurs?: number;
  /** The node type the input is an option of (the node's own or its twin's). */
  'vantage:nodeType'?: string;
}
export interface ProcessDescription { id: string; title: string; description: string; inputs: Record<string, ProcessInput> }

export interface ProcessForm {
  root: HTMLElement;
  /** The inputs to send (only those set and different from the plan's defaults); throws naming a bad field. */
  values(): Record<string, unknown>;
  /** Names of the inputs that store a layer (`write.layer`), with their values. */
  layers(): Record<string, string>;
}

const nodeOf = (k: string) => k.slice(0, k.indexOf('.'));
const optOf = (k: string) => k.slice(k.indexOf('.') + 1);

export function processForm(desc: ProcessDescription, datasets: { id: string; name: string }[], dataset: string): ProcessForm {
  const keys = Object.keys(desc.inputs);
  const datasetNodes = new Set(keys.filter((k) => optOf(k) === 'dataset').map(nodeOf));
  const layerNodes = new Set(keys.filter((k) => optOf(k) === 'layer').map(nodeOf));
  // Per twin node, the type that reads or writes the store: the type of its `dataset` / `layer` option.
  const typeOf = (k: string) => desc.inputs[k]['vantage:nodeType'] ?? /\(node "[^"]*", ([\w.]+)/.exec(desc.inputs[k].description ?? '')?.[1];
  const storeType = new Map<string, string | undefined>();
  for (const k of keys) if ((optOf(k) === 'dataset' || optOf(k) === 'layer') && !storeType.has(nodeOf(k))) storeType.set(nodeOf(k), typeOf(k));
  const hidden = (k: string) => {
    if (optOf(k) === 'store') return true;
    if (!storeType.has(nodeOf(k))) return false;
    const t = storeType.get(nodeOf(k));
    return t ? typeOf(k) !== t : optOf(k) === 'path';
  };
  const controls = new Map<string, { get(): unknown; input: ProcessInput }>();
  const groups = new Map<string, HTMLFieldSetElement>();
  for (const k of keys.filter((x) => !hidden(x))) {
    const input = desc.inputs[k];
    const s = input.schema;
    const node = nodeOf(k), opt = optOf(k);
    let g = groups.get(node);
    if (!g) { g = h('fieldset', {}, h('legend', { textContent: node })); groups.set(node, g); }
    const id = `proc-${k.replace(/[^a-z0-9]/gi, '-')}`;
    const def = s.default;
    let ctl: HTMLElement, get: () => unknown;
    if (opt === 'dataset' && datasetNodes.has(node)) {
      const sel = h('select', { id }, ...datasets.map((d) => h('option', { value: d.id, textContent: d.name })));
      sel.value = dataset;
      ctl = sel; get = () => sel.value;
    } else if (opt === 'layer' && layerNodes.has(node)) {
      const t = h('input', { id, value: String(def ?? (desc.id.replace(/[^a-z0-9_-]/gi, '').toLowerCase() || 'result')) });
      ctl = t; get = () => t.value.trim();
    } else if (Array.isArray(s.enum)) {
      const sel = h('select', { id }, ...(def === undefined ? [h('option', { value: '', textContent: '(default)' })] : []),
        ...(s.enum as unknown[]).map((v) => h('option', { value: JSON.stringify(v), textContent: String(v) })));
      if (def !== undefined) sel.value = JSON.stringify(def);
      ctl = sel; get = () => (sel.value === '' ? undefined : JSON.parse(sel.value));
    } else if (s.type === 'boolean') {
      const c = h('input', { id, type: 'checkbox', checked: def === true });
      // Unticked without a default is "not set" (the node's own default), not false.
      ctl = c; get = () => (c.checked ? true : def === undefined ? undefined : false);
    } else if (s.type === 'number' || s.type === 'integer') {
      const n = h('input', { id, type: 'number', step: s.type === 'integer' ? '1' : 'any', value: def === undefined ? '' : String(def) });
      if (typeof s.minimum === 'number') n.min = String(s.minimum);
      if (typeof s.maximum === 'number') n.max = String(s.maximum);
      ctl = n;
      get = () => {
        if (n.value.trim() === '') return undefined;
        const v = Number(n.value);
        if (!Number.isFinite(v) || (s.type === 'integer' && !Number.isInteger(v))) throw new Error(`${k}: “${n.value}” is not ${s.type === 'integer' ? 'a whole number' : 'a number'}`);
        return v;
      };
    } else if (s.type === 'string') {
      const t = h('input', { id, value: def === undefined ? '' : String(def) });
      ctl = t; get = () => (t.value === '' ? undefined : t.value);
    } else {
      const t = h('textarea', { id, rows: 2, value: def === undefined ? '' : JSON.stringify(def) });
      ctl = t;
      get = () => {
        if (!t.value.trim()) return undefined;
        try { return JSON.parse(t.value); } catch { throw new Error(`${k}: not valid JSON`); }
      };
    }
    ctl.dataset.input = k;
    const req = (input.minOccurs ?? 0) > 0;
    g.append(field(`${opt}${req ? ' *' : ''}`, ctl, input.description));
    controls.set(k, { get, input });
  }
  const root = h('div', { className: 'vt-form vt-proc-form' }, ...groups.values());
  return {
    root,
    values() {
      const out: Record<string, unknown> = {};
      for (const [k, c] of controls) {
        const v = c.get();
        const def = c.input.schema.default;
        if (v === undefined) {
          if ((c.input.minOccurs ?? 0) > 0) throw new Error(`${k} is required`);
          continue;
        }
        if (def !== undefined && JSON.stringify(def) === JSON.stringify(v)) continue;
        out[k] = v;
      }
      // The twin options are what make the plan run on the store: always sent.
      for (const k of keys) if ((optOf(k) === 'dataset' && datasetNodes.has(nodeOf(k))) || (optOf(k) === 'layer' && layerNodes.has(nodeOf(k)))) out[k] = controls.get(k)!.get();
      return out;
    },
    layers() {
      const out: Record<string, string> = {};
      for (const k of keys) if (optOf(k) === 'layer' && layerNodes.has(nodeOf(k))) out[k] = String(controls.get(k)!.get());
      return out;
    },
  };
}
