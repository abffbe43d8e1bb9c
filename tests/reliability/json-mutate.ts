/**
 * JSON mutations for plans and API bodies: type confusions, boundary numbers, huge strings, deep nesting,
 * prototype keys, removed/added/duplicated members. Deep nesting is spliced into the text after
 * JSON.stringify (which could not write it), so the receiver's parser and validators meet it as sent.
 */

const pick = <T>(r: () => number, a: readonly T[]): T => a[Math.floor(r() * a.length)]!;
const DEEP = (d: number, open: string, close: string) => `\u0001DEEP:${d}:${open}${close}\u0001`;

function value(r: () => number): unknown {
  const c = Math.floor(r() * 22);
  switch (c) {
    case 0: return null;
    case 1: return r() < 0.5;
    case 2: return 0;
    case 3: return -1;
    case 4: return pick(r, [1e308, -1e308, 2 ** 53 + 2, -(2 ** 63), 0.5, 1e-320, 4294967296, 65536]);
    case 5: return '';
    case 6: return 'x'.repeat(pick(r, [65, 257, 10_001, 300_000]));
    case 7: return [];
    case 8: return {};
    case 9: return DEEP(pick(r, [50, 1_000, 20_000, 200_000]), '[', ']');
    case 10: return DEEP(pick(r, [50, 1_000, 20_000]), '{"a":', '}');
    case 11: return JSON.parse('{"__proto__":{"polluted":true},"constructor":{"prototype":{"x":1}}}');
    case 12: return pick(r, ['\u0000', '\ud800', '\uffff', '../../etc/passwd', '/etc/passwd', 'C:\\x', '%00', '<script>', '${x}', '\u202e']);
    case 13: return pick(r, ['8', '-1', 'NaN', 'Infinity', 'true', 'null', '1e999']);
    case 14: return [1, 'a', null, {}];
    case 15: return { type: 'point', position: [0, 0, 0] };
    case 16: return pick(r, ['view', 'edit', 'admin', 'annotation', 'measurement', 'selection', 'view-state', 'statistical', 'classify']);
    case 17: return Math.floor(r() * 1000) - 500;
    case 18: return Array.from({ length: pick(r, [3, 100, 10_000]) }, (_, i) => i);
    case 19: return 'a'.repeat(64);
    default: return pick(r, ['r', 'x', 'readers.las', 'filters.outliers', 'writers.las', 'read', 'write', 'outliers']);
  }
}

/** Every path (keys/indices) of a JSON value, the root included. */
function paths(v: unknown, at: (string | number)[] = [], out: (string | number)[][] = []): (string | number)[][] {
  out.push(at);
  if (Array.isArray(v)) v.forEach((x, i) => paths(x, [...at, i], out));
  else if (v && typeof v === 'object') for (const k of Object.keys(v)) paths((v as Record<string, unknown>)[k], [...at, k], out);
  return out;
}

function parentOf(root: unknown, p: (string | number)[]): { parent: Record<string | number, unknown> | unknown[] | undefined; key: string | number | undefined } {
  let cur = root as Record<string | number, unknown>;
  for (const k of p.slice(0, -1)) cur = cur[k] as Record<string | number, unknown>;
  return { parent: p.length ? cur : undefined, key: p[p.length - 1] };
}

/** Stringify, splicing deep nesting markers in as real nested text. */
export function toText(v: unknown): string {
  return JSON.stringify(v).replace(/"\\u0001DEEP:(\d+):([^"\\]*(?:\\.[^"\\]*)*?)\\u0001"/g, (_m, d: string, pair: string) => {
    const un = JSON.parse(`"${pair}"`) as string;
    const open = un.slice(0, un.length - 1), close = un.slice(-1);
    const n = Number(d);
    return open.repeat(n) + (open.endsWith(':') ? '1' : '') + close.repeat(n);
  });
}

/** One to three structural mutations of `base` (never mutated itself). */
export function mutateJson(base: unknown, r: () => number): { text: string; what: string } {
  let doc: unknown = structuredClone(base);
  const what: string[] = [];
  const n = r() < 0.6 ? 1 : r() < 0.6 ? 2 : 3;
  for (let k = 0; k < n; k++) {
    const all = paths(doc);
    const p = pick(r, all);
    const { parent, key } = parentOf(doc, p);
    const op = Math.floor(r() * 6);
    const name = p.join('.') || '(root)';
    if (!parent || key === undefined) {
      if (op < 2) { doc = value(r); what.push('root replaced'); } else if (doc && typeof doc === 'object' && !Array.isArray(doc)) {
        (doc as Record<string, unknown>)[pick(r, ['extra', '__proto__', 'constructor', 'settings', 'nodes', 'connections'])] = value(r);
        what.push('root member set');
      }
      continue;
    }
    if (op <= 2) { (parent as Record<string | number, unknown>)[key] = value(r); what.push(`${name} replaced`); }
    else if (op === 3) {
      if (Array.isArray(parent)) parent.splice(Number(key), 1); else delete (parent as Record<string, unknown>)[key];
      what.push(`${name} removed`);
    } else if (op === 4) {
      const target = (parent as Record<string | number, unknown>)[key];
      if (Array.isArray(target)) { target.push(structuredClone(target[0] ?? value(r))); what.push(`${name} element duplicated`); }
      else if (target && typeof target === 'object') { (target as Record<string, unknown>)[pick(r, ['unknown', 'id', 'type', 'options', '__proto__', ''])] = value(r); what.push(`${name} member added`); }
      else { (parent as Record<string | number, unknown>)[key] = [target]; what.push(`${name} wrapped in an array`); }
    } else {
      const other = pick(r, all);
      if (other.length > p.length && other.slice(0, p.length).every((x, i) => x === p[i])) continue; // a subtree of itself
      const { parent: op2, key: k2 } = parentOf(doc, other);
      const src = op2 && k2 !== undefined ? (op2 as Record<string | number, unknown>)[k2] : doc;
      (parent as Record<string | number, unknown>)[key] = structuredClone(src);
      what.push(`${name} set to ${other.join('.') || '(root)'}`);
    }
  }
  return { text: toText(doc), what: what.join('; ') || 'unchanged' };
}
