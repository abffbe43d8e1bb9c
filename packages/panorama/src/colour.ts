/**
 * The thick client's colour rules (apps/web/src/material.ts's vertex shader, apps/web/src/three/style.ts's
 * defaults) on typed arrays, from @vantage/styles' tables: one RGBA8 word per point (byte order r, g, b, a in
 * memory; alpha 0 = not drawn).
 *
 * - rgb: the stored colour (16-bit colours shifted to 8 bits); grey 200 without colours (the viewer's).
 * - elevation: the ramp over z, default range the z range of every drawn dataset (equal heights, equal colours).
 * - intensity: grey over the intensity range, default the dimension's min..max.
 * - classification: the class palette; the classes from the dataset's own classification or from a layer
 *   attribute (`classAttr`); a dataset without that attribute falls back to its own classes (the viewer's).
 * - returns: RETURN_COLORS (single, first of many, last of many, intermediate).
 * - attribute: the ramp over the value range (default the dimension's or layer attribute's recorded range;
 *   symmetric about 0 for the diverging ramp), NO_VALUE_COLOR without a value; `clip` hides values outside.
 * A hidden class is not drawn in any style (the shader tests the class in every style).
 */
import { NO_VALUE_COLOR, RAMPS, RETURN_COLORS, STYLES, classTable, rampColor, rampPosition, type RampName } from '@vantage/styles';
import { columnId, type Column, type DatasetHandle, type NodeData } from './cache.ts';
import { PanoramaInputError, type PanoramaStyle } from './types.ts';

/** Ramp lookup resolution: 4096 steps keep every channel within 1 of rampColor(t) (stops ≥ 1/6 apart). */
const RAMP_STEPS = 4096;
const rampCache = new Map<RampName, Uint32Array>();

export const pack = (r: number, g: number, b: number, a = 255): number => (r | (g << 8) | (b << 16) | (a << 24)) >>> 0;

/** A ramp as packed words at t = i / (RAMP_STEPS − 1). */
export function rampWords(name: RampName): Uint32Array {
  let t = rampCache.get(name);
  if (!t) {
    t = new Uint32Array(RAMP_STEPS);
    for (let i = 0; i < RAMP_STEPS; i++) { const c = rampColor(name, i / (RAMP_STEPS - 1)); t[i] = pack(c[0], c[1], c[2]); }
    rampCache.set(name, t);
  }
  return t;
}

/** The style as one dataset draws it: every default resolved, the columns it reads named. */
export interface DatasetStyle {
  /** Names the colours in the node cache (style, ramp, ranges, hidden classes, column versions). */
  key: string;
  style: PanoramaStyle['style'];
  ramp: RampName;
  /** Column ids (cache.ts columnId) the colouring reads. */
  columns: string[];
  /** The class column id (dataset classification, or a layer attribute in the classification style); null: none. */
  classColumn: string | null;
  classFromValue: boolean;
  /** Hidden classes, sorted. */
  hidden: number[];
  /** The attribute style's value column id; null: this dataset lacks it (every point without value). */
  valueColumn: string | null;
  /** The value column's no-data (layer attributes); null for dimensions. */
  noData: number | null;
  range: [number, number];
  clip: boolean;
}

const same = (a: number[]): number[] => [...new Set(a)].sort((x, y) => x - y);

/** A dimension's recorded range in this dataset, or undefined when it has no such dimension. */
function attributeInfo(h: DatasetHandle, name: string): { min: number; max: number; noData: number | null } | undefined {
  const d = h.meta.dimensions.find((x) => x.name === name);
  if (d) return { min: d.min ?? 0, max: d.max ?? 1, noData: null };
  return undefined;
}

/**
 * Each dataset's style. `layerAttr` gives a layer attribute's stats (from the dataset's LayerMeta). Throws a
 * PanoramaInputError naming `attr` / `cls` when no drawn dataset has the attribute.
 */
export function resolveStyles(
  s: PanoramaStyle, handles: DatasetHandle[],
  layerAttr: (h: DatasetHandle, name: string) => { min: number | null; max: number | null; noData: number | 'NaN' } | undefined,
  zRange: [number, number],
): DatasetStyle[] {
  const info = (h: DatasetHandle, name: string): { min: number; max: number; noData: number | null } | undefined => {
    const a = attributeInfo(h, name);
    if (a) return a;
    const l = layerAttr(h, name);
    return l ? { min: l.min ?? 0, max: l.max ?? 1, noData: l.noData === 'NaN' ? NaN : l.noData } : undefined;
  };
  if (!STYLES.includes(s.style)) throw new PanoramaInputError('style', `unknown style "${String(s.style)}" (one of ${STYLES.join(', ')})`);
  if (!RAMPS.includes(s.ramp)) throw new PanoramaInputError('ramp', `unknown ramp "${String(s.ramp)}" (one of ${RAMPS.join(', ')})`);
  const hidden = same(s.hidden);
  if (s.style === 'attribute') {
    const name = s.attribute ?? 'intensity';
    if (!handles.some((h) => info(h, name))) throw new PanoramaInputError('attr', `no drawn dataset has the attribute "${name}"`);
  }
  const clsName = s.classAttr ?? 'classification';
  if (s.style === 'classification' && clsName !== 'classification' && !handles.some((h) => info(h, clsName))) {
    throw new PanoramaInputError('cls', `no drawn dataset has the class attribute "${clsName}"`);
  }
  return handles.map((h) => {
    const own = columnId(h, 'classification') ?? null;
    const fromLayer = s.style === 'classification' && clsName !== 'classification' && info(h, clsName) ? columnId(h, clsName)! : null;
    const classColumn = fromLayer ?? own;
    let valueColumn: string | null = null, noData: number | null = null;
    let range: [number, number] = [0, 1];
    if (s.style === 'attribute') {
      const name = s.attribute ?? 'intensity';
      const a = info(h, name);
      if (a) {
        valueColumn = columnId(h, name)!;
        noData = a.noData;
        range = s.valueRange ?? defaultValueRange(a.min, a.max, s.ramp);
      } else range = s.valueRange ?? [0, 1];
    } else if (s.style === 'intensity') {
      const d = h.meta.dimensions.find((x) => x.name === 'intensity');
      range = s.intensityRange ?? [d?.min ?? 0, d?.max ?? 65535];
      valueColumn = d ? 'intensity' : null;
    } else if (s.style === 'elevation') range = s.elevRange ?? zRange;
    if (fromLayer) {
      const a = info(h, clsName)!;
      noData = a.noData;
    }
    const clip = s.style === 'attribute' && !!s.clip;
    const columns = [classColumn, valueColumn, s.style === 'rgb' ? columnId(h, 'rgb') : undefined].filter((c): c is string => !!c);
    if (s.style === 'returns') columns.push(...['returnNumber', 'numberOfReturns'].filter((c) => columnId(h, c)));
    const key = JSON.stringify([s.style, s.ramp, hidden, classColumn, valueColumn, noData, range, clip]);
    return { key, style: s.style, ramp: s.ramp, columns, hidden, classColumn, classFromValue: !!fromLayer, valueColumn, noData, range, clip };
  });
}

/** The viewer's default range of an attribute (apps/web/src/state.ts defaultValueRange, without the robust sample). */
export function defaultValueRange(min: number, max: number, ramp: RampName): [number, number] {
  if (ramp !== 'diverging') return [min, max];
  const extreme = Math.max(Math.abs(min), Math.abs(max)) || 1;
  return [-extreme, extreme];
}

const NO_VALUE = pack(NO_VALUE_COLOR[0], NO_VALUE_COLOR[1], NO_VALUE_COLOR[2]);
const RET = {
  single: pack(...RETURN_COLORS.single), first: pack(...RETURN_COLORS.first),
  last: pack(...RETURN_COLORS.last), intermediate: pack(...RETURN_COLORS.intermediate),
};

/** The colours of one node's points under a dataset's style (fresh array; `out` to fill one given). */
export function colourNode(st: DatasetStyle, d: NodeData, out: Uint32Array = new Uint32Array(d.count)): Uint32Array {
  const n = d.count, cols = d.columns;
  const classes = classTable(st.hidden);
  const klass = st.classColumn ? cols.get(st.classColumn) : undefined;
  const noData = st.noData, nanNoData = noData !== null && noData !== noData;
  const isNone = (v: number): boolean => noData !== null && (nanNoData ? v !== v : v === noData || v !== v);
  // Alpha from the class (hidden classes 0); a point without a class value keeps 255 and (classification
  // style over a layer) is drawn NO_VALUE grey.
  const classWord = (i: number): number => {
    if (!klass) return pack(0, 0, 0, 255);
    const c = klass[i];
    if (st.classFromValue && isNone(c)) return NO_VALUE;
    const k = (c as number) & 255;
    return pack(classes[k * 4], classes[k * 4 + 1], classes[k * 4 + 2], classes[k * 4 + 3]);
  };
  const [lo, hi] = st.range;
  switch (st.style) {
    case 'rgb': {
      const rgb = cols.get('rgb');
      for (let i = 0; i < n; i++) {
        const a = classWord(i) >>> 24;
        out[i] = rgb ? pack(rgb[i * 3], rgb[i * 3 + 1], rgb[i * 3 + 2], a) : pack(200, 200, 200, a);
      }
      break;
    }
    case 'elevation': {
      const ramp = rampWords(st.ramp), p = d.positions, z0 = d.centre[2], top = RAMP_STEPS - 1;
      for (let i = 0; i < n; i++) {
        const w = ramp[Math.round(rampPosition(p[i * 3 + 2] + z0, lo, hi) * top)];
        out[i] = ((w & 0xffffff) | ((classWord(i) >>> 24) << 24)) >>> 0;
      }
      break;
    }
    case 'intensity': {
      const v = st.valueColumn ? cols.get(st.valueColumn) : undefined, w = Math.max(hi - lo, 1e-9);
      for (let i = 0; i < n; i++) {
        const g = v ? Math.round(Math.min(1, Math.max(0, (v[i] - lo) / w)) * 255) : 0;
        out[i] = pack(g, g, g, classWord(i) >>> 24);
      }
      break;
    }
    case 'classification':
      for (let i = 0; i < n; i++) out[i] = classWord(i);
      break;
    case 'returns': {
      const rn = cols.get('returnNumber'), nr = cols.get('numberOfReturns');
      for (let i = 0; i < n; i++) {
        const r = rn ? rn[i] : 1, k = nr ? nr[i] : 1;
        const w = k <= 1 ? RET.single : r <= 1 ? RET.first : r >= k ? RET.last : RET.intermediate;
        out[i] = ((w & 0xffffff) | ((classWord(i) >>> 24) << 24)) >>> 0;
      }
      break;
    }
    case 'attribute': {
      const v: Column | undefined = st.valueColumn ? cols.get(st.valueColumn) : undefined;
      const ramp = rampWords(st.ramp), top = RAMP_STEPS - 1;
      for (let i = 0; i < n; i++) {
        let a = classWord(i) >>> 24;
        const x = v ? v[i] : NaN;
        const none = !v || isNone(x);
        if (st.clip && (none || x < lo || x > hi)) a = 0;
        const w = none ? NO_VALUE : ramp[Math.round(rampPosition(x, lo, hi) * top)];
        out[i] = ((w & 0xffffff) | (a << 24)) >>> 0;
      }
      break;
    }
  }
  return out;
}

/** The columns a style reads that a node lacks (ids), for the cache to add. */
export function missingColumns(st: DatasetStyle, d: NodeData): string[] {
  return st.columns.filter((c) => !d.columns.has(c));
}

export type { Column };
