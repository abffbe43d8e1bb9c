/** The view (dataset, camera, style, budgets, navigation) as URL hash parameters, so a copied link reopens it. */
import { RAMPS, SIZE_MODES, STYLES, type RampName, type SizeMode, type StyleName } from './material.ts';
import { NAV_MODES, type NavMode } from './controls.ts';

export const PRESETS = {
  phone: { pointBudget: 1_000_000, memoryMB: 256, maxSSE: 3 },
  laptop: { pointBudget: 3_000_000, memoryMB: 1024, maxSSE: 1.5 },
  workstation: { pointBudget: 10_000_000, memoryMB: 4096, maxSSE: 1 },
} as const;
export type PresetName = keyof typeof PRESETS | 'custom';

export interface StyleState {
  style: StyleName; ramp: RampName; attribute: string;
  intensityRange: [number, number] | null; valueRange: [number, number] | null; elevRange: [number, number] | null;
  /** Attribute style: show only the points whose value is inside the range (a filter, e.g. on a layer's outlier flag). */
  clip: boolean;
  /** Classification style: the attribute holding the classes, the dataset's own or a layer's (`classes.classification`). */
  classAttr: string;
  /** Show only the points whose value of this attribute is 1 (e.g. `change.change_significant`); null: all. */
  mask: string | null;
  /** The layer whose change regions are outlined (`GET …/layers/{layer}/regions`); null: none. */
  regions: string | null;
  hidden: number[]; size: number; sizeMode: SizeMode; round: boolean;
  edl: boolean; edlStrength: number; edlRadius: number;
  /** Screen-space ambient occlusion from the points' depth (ssao.ts): on, strength, radius (m). */
  ssao: boolean; ssaoStrength: number; ssaoRadius: number;
}

/** One dataset's own style in a scene (`viewer.datasetStyle`), the part a link keeps: colour style, point size, attribute. */
export type DatasetStyle = Partial<Pick<StyleState, 'style' | 'size' | 'attribute'>>;
export const DATASET_STYLE_KEYS = ['style', 'size', 'attribute'] as const;

export interface ViewState extends StyleState {
  /** Per-dataset overrides of the scene's style, by dataset id (`dstyle=<id>:<style|->:<size|->[:<attribute>],…`). */
  dsStyles: Record<string, DatasetStyle>;
  ds: string | null;
  /** A workspace: every dataset of it in one scene (`#ws=<id>`). */
  ws: string | null;
  /** A share link's token: the workspace it shows (its render configuration, datasets) and the rights to see it. */
  share: string | null;
  /** The globe view (CesiumJS, `view=globe`) instead of the three.js view; the camera and style are the same. */
  globe: boolean;
  /** Camera position and target, real (dataset) coordinates. */
  cam: [number, number, number, number, number, number] | null;
  preset: PresetName; pointBudget: number; memoryMB: number; maxSSE: number;
  nav: NavMode;
}

export function defaultView(): ViewState {
  return {
    ds: null, ws: null, share: null, globe: false, cam: null, dsStyles: {}, style: 'rgb', ramp: 'viridis', attribute: 'intensity', intensityRange: null, valueRange: null, elevRange: null, clip: false,
    classAttr: 'classification', mask: null, regions: null, hidden: [], size: 1.5, sizeMode: 'adaptive', round: true, edl: true, edlStrength: 1, edlRadius: 1.4,
    ssao: false, ssaoStrength: 1, ssaoRadius: 1.5,
    preset: 'laptop', ...PRESETS.laptop, nav: 'orbit',
  };
}

const nums = (s: string | null) => (s ? s.split(',').map(Number) : null);
const pair = (s: string | null): [number, number] | null => { const v = nums(s); return v && v.length === 2 && v.every(Number.isFinite) ? [v[0], v[1]] : null; };
const pick = <T extends string>(list: readonly T[], v: string | null, d: T): T => (v && (list as readonly string[]).includes(v) ? (v as T) : d);

export function parseView(hash: string): ViewState {
  const v = defaultView();
  const p = new URLSearchParams(hash.replace(/^#/, ''));
  v.ds = p.get('ds');
  v.ws = p.get('ws');
  v.share = p.get('share');
  v.globe = p.get('view') === 'globe';
  const cam = nums(p.get('cam'));
  if (cam && cam.length === 6 && cam.every(Number.isFinite)) v.cam = cam as ViewState['cam'];
  v.style = pick(STYLES, p.get('style'), v.style);
  v.ramp = pick(RAMPS, p.get('ramp'), v.ramp);
  v.attribute = p.get('attr') ?? v.attribute;
  v.intensityRange = pair(p.get('irange'));
  v.valueRange = pair(p.get('vrange'));
  v.clip = p.get('clip') === '1';
  v.classAttr = p.get('cls') ?? v.classAttr;
  v.mask = p.get('mask');
  v.regions = p.get('regions');
  v.elevRange = pair(p.get('zrange'));
  v.hidden = (nums(p.get('hide')) ?? []).filter(Number.isInteger);
  if (p.has('size')) v.size = Number(p.get('size')) || v.size;
  v.sizeMode = pick(SIZE_MODES, p.get('sizeMode'), v.sizeMode);
  if (p.has('shape')) v.round = p.get('shape') !== 'square';
  if (p.has('edl')) {
    const e = nums(p.get('edl'))!;
    v.edl = e[0] === 1; if (Number.isFinite(e[1])) v.edlStrength = e[1]; if (Number.isFinite(e[2])) v.edlRadius = e[2];
  }
  v.ssao = p.get('ssao') === '1';
  const f = (k: string, d: number) => { const x = Number(p.get(k)); return p.has(k) && Number.isFinite(x) && x >= 0 ? x : d; };
  v.ssaoStrength = f('ssaoStrength', v.ssaoStrength); v.ssaoRadius = f('ssaoRadius', v.ssaoRadius) || v.ssaoRadius;
  const preset = p.get('preset');
  if (preset && preset in PRESETS) { v.preset = preset as PresetName; Object.assign(v, PRESETS[preset as keyof typeof PRESETS]); }
  if (p.has('budget')) { v.pointBudget = Number(p.get('budget')) || v.pointBudget; v.preset = 'custom'; }
  if (p.has('mem')) { v.memoryMB = Number(p.get('mem')) || v.memoryMB; v.preset = 'custom'; }
  if (p.has('sse')) { v.maxSSE = Number(p.get('sse')) || v.maxSSE; v.preset = 'custom'; }
  if (preset && preset in PRESETS && !p.has('budget') && !p.has('mem') && !p.has('sse')) v.preset = preset as PresetName;
  v.nav = pick(NAV_MODES, p.get('nav'), v.nav);
  v.dsStyles = parseDatasetStyles(p.get('dstyle'));
  return v;
}

/** `dstyle=` entries: `<id>:<style|->:<size|->[:<attribute>]`; unknown styles and bad sizes are left out. */
function parseDatasetStyles(text: string | null): Record<string, DatasetStyle> {
  const out: Record<string, DatasetStyle> = {};
  for (const entry of text ? text.split(',') : []) {
    const [id, style, size, ...attr] = entry.split(':');
    if (!id) continue;
    const d: DatasetStyle = {};
    if (style && (STYLES as readonly string[]).includes(style)) d.style = style as StyleName;
    const n = Number(size);
    if (size && size !== '-' && Number.isFinite(n) && n > 0) d.size = n;
    if (attr.length && attr.join(':')) d.attribute = attr.join(':');
    if (Object.keys(d).length) out[id] = d;
  }
  return out;
}

function formatDatasetStyles(all: Record<string, DatasetStyle>): string {
  return Object.entries(all).filter(([, d]) => Object.keys(d).length)
    .map(([id, d]) => [id, d.style ?? '-', d.size ?? '-', ...(d.attribute ? [d.attribute] : [])].join(':')).join(',');
}

export function formatView(v: ViewState): string {
  const p = new URLSearchParams();
  if (v.share) p.set('share', v.share);
  if (v.ws && !v.share) p.set('ws', v.ws);
  if (v.ds && !(v.ws && !v.share)) p.set('ds', v.ds);
  if (v.globe) p.set('view', 'globe');
  if (v.cam) p.set('cam', v.cam.map((x) => x.toFixed(3)).join(','));
  p.set('style', v.style);
  if (v.style === 'attribute') p.set('attr', v.attribute);
  if (v.style === 'attribute' || v.style === 'elevation') p.set('ramp', v.ramp);
  if (v.intensityRange) p.set('irange', v.intensityRange.join(','));
  if (v.valueRange) p.set('vrange', v.valueRange.join(','));
  if (v.style === 'attribute' && v.clip) p.set('clip', '1');
  if (v.style === 'classification' && v.classAttr !== 'classification') p.set('cls', v.classAttr);
  if (v.mask) p.set('mask', v.mask);
  if (v.regions) p.set('regions', v.regions);
  if (v.elevRange) p.set('zrange', v.elevRange.join(','));
  if (v.hidden.length) p.set('hide', v.hidden.join(','));
  p.set('size', String(v.size));
  p.set('sizeMode', v.sizeMode);
  p.set('shape', v.round ? 'round' : 'square');
  p.set('edl', [v.edl ? 1 : 0, v.edlStrength, v.edlRadius].join(','));
  if (v.ssao) { p.set('ssao', '1'); p.set('ssaoStrength', String(v.ssaoStrength)); p.set('ssaoRadius', String(v.ssaoRadius)); }
  p.set('preset', v.preset);
  if (v.preset === 'custom') { p.set('budget', String(v.pointBudget)); p.set('mem', String(v.memoryMB)); p.set('sse', String(v.maxSSE)); }
  p.set('nav', v.nav);
  const ds = formatDatasetStyles(v.dsStyles ?? {});
  if (ds) p.set('dstyle', ds);
  return '#' + p.toString().replace(/%2C/g, ',').replace(/%3A/g, ':');
}

/** The view a workspace's render configuration asks for (unknown or invalid entries are left as they are). */
export function viewFromRenderConfig(v: ViewState, c: Record<string, unknown>): ViewState {
  const out = { ...v };
  const str = (k: string) => (typeof c[k] === 'string' ? (c[k] as string) : undefined);
  const n = (k: string) => (typeof c[k] === 'number' && Number.isFinite(c[k]) ? (c[k] as number) : undefined);
  out.style = pick(STYLES, str('style') ?? null, v.style);
  out.ramp = pick(RAMPS, str('ramp') ?? null, v.ramp);
  out.sizeMode = pick(SIZE_MODES, str('sizeMode') ?? null, v.sizeMode);
  out.attribute = str('attribute') ?? v.attribute;
  if (Array.isArray(c.valueRange) && c.valueRange.length === 2 && c.valueRange.every(Number.isFinite)) out.valueRange = [c.valueRange[0], c.valueRange[1]];
  if (typeof c.clip === 'boolean') out.clip = c.clip;
  out.classAttr = str('classAttribute') ?? v.classAttr;
  if (typeof c.mask === 'string' || c.mask === null) out.mask = c.mask;
  if (typeof c.regions === 'string' || c.regions === null) out.regions = c.regions;
  if (typeof c.edl === 'boolean') out.edl = c.edl;
  if (typeof c.ssao === 'boolean') out.ssao = c.ssao;
  if (Array.isArray(c.hiddenClasses)) out.hidden = c.hiddenClasses.filter(Number.isInteger) as number[];
  out.size = n('pointSize') ?? v.size;
  // `datasets: { <id>: { style, pointSize, attribute } }`: each dataset's own style, as the owner left it.
  if (c.datasets && typeof c.datasets === 'object' && !Array.isArray(c.datasets)) {
    const ds: Record<string, DatasetStyle> = {};
    for (const [id, raw] of Object.entries(c.datasets as Record<string, unknown>)) {
      if (!raw || typeof raw !== 'object') continue;
      const r = raw as Record<string, unknown>, d: DatasetStyle = {};
      if (typeof r.style === 'string' && (STYLES as readonly string[]).includes(r.style)) d.style = r.style as StyleName;
      if (typeof r.pointSize === 'number' && Number.isFinite(r.pointSize) && r.pointSize > 0) d.size = r.pointSize;
      if (typeof r.attribute === 'string') d.attribute = r.attribute;
      if (Object.keys(d).length) ds[id] = d;
    }
    out.dsStyles = { ...v.dsStyles, ...ds };
  }
  const budget = n('pointBudget'), mem = n('memoryMB'), sse = n('maxSSE');
  if (budget !== undefined || mem !== undefined || sse !== undefined) {
    out.pointBudget = budget ?? v.pointBudget; out.memoryMB = mem ?? v.memoryMB; out.maxSSE = sse ?? v.maxSSE; out.preset = 'custom';
  }
  return out;
}

/**
 * The range an attribute is coloured over unless the view sets one: its recorded min..max, or, for the diverging
 * ramp, symmetric about 0 (-m..m, m the larger magnitude) so that white is "no change" and equal rises and
 * drops get equally strong colours.
 */
export function defaultValueRange(min: number, max: number, ramp: RampName, sample?: RangeSample | null): [number, number] {
  if (ramp !== 'diverging') return [min, max];
  const extreme = Math.max(Math.abs(min), Math.abs(max)) || 1;
  const m = sample ? robustMagnitude(sample) : null;
  return m !== null && m < extreme ? [-m, m] : [-extreme, extreme];
}

/** Values of an attribute at some points (the root node's: a uniform subsample of the dataset). */
export interface RangeSample { values: ArrayLike<number>; noData: number | null }

/**
 * The 99th percentile of |value| over a sample, or null below 50 values. A change layer's extremes are a few
 * isolated points (noise returns in the air, whose cylinders hold one or two points, reach ± the cylinder's
 * half-length: ±30 m on the demo while its buildings change by 5-10 m), so min..max would paint every real
 * change near-white.
 */
export function robustMagnitude(s: RangeSample): number | null {
  const a: number[] = [];
  for (let i = 0; i < s.values.length; i++) {
    const v = s.values[i];
    if (Number.isFinite(v) && v !== s.noData) a.push(Math.abs(v));
  }
  if (a.length < 50) return null;
  a.sort((x, y) => x - y);
  const m = a[Math.min(a.length - 1, Math.floor(0.99 * a.length))];
  return m > 0 ? m : null;
}

/** The ramp an attribute gets when it is chosen: diverging for signed values (e.g. change_distance), else the current one. */
export function rampFor(min: number, max: number, current: RampName): RampName {
  return min < 0 && max > 0 ? 'diverging' : current === 'diverging' ? 'viridis' : current;
}
