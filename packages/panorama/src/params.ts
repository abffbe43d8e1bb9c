/**
 * The view parameters of the panorama API (`GET /api/panoramas`, `/pick`, `/viewpoints`): their validation.
 * The tile routes validate requests with these zod schemas. The names, defaults and limits the schemas are
 * built over live in names.ts (`@vantage/panorama/names`: no zod, what the thin and WebXR pages import) and
 * are re-exported here, so a server module needs one import.
 *
 * Parsing also normalises: numbers are rounded to what changes an image (positions to 1 mm, angles to
 * 0.001°), a heading is wrapped to [0, 360), defaults are filled in, so two requests for the same picture
 * get the same canonical form (`canonicalJson`) and so the same content-addressed key. The renderer is given
 * the normalised values, so the picture behind a key is exactly what the key says.
 */
import { z } from 'zod';
import { RAMPS, STYLES } from '@vantage/styles';
import {
  IMAGE_FORMATS, PANORAMA_DEFAULTS, PANORAMA_LAYERS, PANORAMA_LIMITS, DEFAULT_SIZES, PROJECTIONS, SHAPES,
  type ImageFormat, type PanoramaLayer, type PanoramaParams, type StyleParam, type ViewParam,
} from './names.ts';

// The names, limits and defaults live in names.ts (zod-free, for the browser pages); the routes import them from here too.
export * from './names.ts';

/** The file extension of a layer on the content URL `/api/panoramas/v/<key>.<ext>`. */
export function panoramaExt(layer: PanoramaLayer, format: ImageFormat): string {
  if (layer === 'depth') return 'depth.gz';
  if (layer === 'id') return 'id.gz';
  return format === 'jpeg' ? 'jpg' : format;
}
/** The extensions the content URL takes, and what each is. */
export const PANORAMA_EXTS: Readonly<Record<string, { layer: PanoramaLayer; format: ImageFormat | null }>> = {
  jpg: { layer: 'color', format: 'jpeg' },
  webp: { layer: 'color', format: 'webp' },
  png: { layer: 'color', format: 'png' },
  'depth.gz': { layer: 'depth', format: null },
  'id.gz': { layer: 'id', format: null },
};
/** A content key: 32 hex digits (128 bits of a SHA-256 of the canonical form). */
export const PANORAMA_KEY_RE = /^[0-9a-f]{32}$/;

/** A dataset id, the store's rule (@vantage/store DATASET_ID_RE, repeated here so a browser bundle needs no store). */
const DATASET_ID = /^[a-z0-9][a-z0-9-]{0,63}$/;

const round = (v: number, step: number): number => {
  const r = Math.round(v / step) * step;
  return Number(r.toFixed(Math.max(0, Math.ceil(-Math.log10(step))))) + 0; // + 0: no -0 in the canonical form
};

/** Comma-separated finite numbers, exactly `n` of them (or any count when n is null). */
function numbers(s: string, n: number | null): number[] | null {
  const parts = s.split(',');
  if (n !== null && parts.length !== n) return null;
  const v = parts.map((p) => (p.trim() === '' ? NaN : Number(p)));
  return v.every(Number.isFinite) ? v : null;
}

const num = (what: string, lo: number, hi: number, opts: { exclusiveLo?: boolean; step: number }) =>
  z.string().transform((s, ctx) => {
    const v = s.trim() === '' ? NaN : Number(s);
    const low = opts.exclusiveLo ? v > lo : v >= lo;
    if (!Number.isFinite(v) || !low || v > hi) {
      ctx.addIssue({ code: 'custom', message: `${what} must be a number ${opts.exclusiveLo ? 'above' : 'from'} ${lo} ${opts.exclusiveLo ? 'and at most' : 'to'} ${hi}` });
      return z.NEVER;
    }
    return round(v, opts.step);
  });

const int = (what: string, lo: number, hi: number) =>
  z.string().transform((s, ctx) => {
    const v = /^\s*\d{1,12}\s*$/.test(s) ? Number(s) : NaN;
    if (!Number.isInteger(v) || v < lo || v > hi) {
      ctx.addIssue({ code: 'custom', message: `${what} must be an integer from ${lo} to ${hi}` });
      return z.NEVER;
    }
    return v;
  });

const DatasetList = z.string().transform((s, ctx) => {
  const ids = s.split(',').map((x) => x.trim()).filter((x) => x !== '');
  const bad = ids.find((x) => !DATASET_ID.test(x));
  if (!ids.length || bad !== undefined) {
    ctx.addIssue({ code: 'custom', message: bad !== undefined ? `"${bad.slice(0, 80)}" is not a dataset id (lowercase letters, digits and "-")` : 'name at least one dataset id (datasets=a,b)' });
    return z.NEVER;
  }
  const unique = [...new Set(ids)]; // the order stays: the first dataset's CRS is the frame of the render
  if (unique.length > PANORAMA_LIMITS.maxDatasets) {
    ctx.addIssue({ code: 'custom', message: `at most ${PANORAMA_LIMITS.maxDatasets} datasets are drawn together (${unique.length} were named)` });
    return z.NEVER;
  }
  return unique;
});

const Position = z.string().transform((s, ctx) => {
  const v = numbers(s, 3);
  if (!v) {
    ctx.addIssue({ code: 'custom', message: 'position must be 3 finite numbers x,y,z in the first dataset\'s CRS' });
    return z.NEVER;
  }
  return v.map((x) => round(x, 0.001)) as [number, number, number];
});

const Range = (what: string) => z.string().transform((s, ctx) => {
  const v = numbers(s, 2);
  if (!v || v[0] > v[1]) {
    ctx.addIssue({ code: 'custom', message: `${what} must be two finite numbers min,max with min ≤ max` });
    return z.NEVER;
  }
  return v as [number, number];
});

const Classes = z.string().transform((s, ctx) => {
  if (s.trim() === '') return [];
  const v = numbers(s, null);
  if (!v || v.some((c) => !Number.isInteger(c) || c < 0 || c > 255)) {
    ctx.addIssue({ code: 'custom', message: 'hide must be class values 0-255, comma-separated' });
    return z.NEVER;
  }
  return [...new Set(v)].sort((a, b) => a - b);
});

const Edl = z.string().transform((s, ctx): { strength: number; radius: number } | null => {
  // Three forms: "0" (off), "strength,radius", and the viewer's own "on,strength,radius" (state.ts).
  const v = numbers(s, null);
  const L = PANORAMA_LIMITS;
  let e: { strength: number; radius: number } | null | undefined;
  if (v?.length === 1 && (v[0] === 0 || v[0] === 1)) e = v[0] === 0 ? null : { ...PANORAMA_DEFAULTS.edl };
  else if (v?.length === 2) e = { strength: v[0], radius: v[1] };
  else if (v?.length === 3 && (v[0] === 0 || v[0] === 1)) e = v[0] === 0 ? null : { strength: v[1], radius: v[2] };
  if (e && (!(e.strength >= 0 && e.strength <= L.maxEdlStrength) || !(e.radius > 0 && e.radius <= L.maxEdlRadius))) e = undefined;
  if (e === undefined) {
    ctx.addIssue({ code: 'custom', message: `edl must be 0 (off) or strength,radius (strength 0-${L.maxEdlStrength}, radius above 0 and at most ${L.maxEdlRadius} pixels)` });
    return z.NEVER;
  }
  return e && { strength: round(e.strength, 0.001), radius: round(e.radius, 0.001) };
});

const Background = z.string().transform((s, ctx) => {
  const m = /^#?([0-9a-fA-F]{6})$/.exec(s.trim());
  if (!m) {
    ctx.addIssue({ code: 'custom', message: 'bg must be a colour as 6 hex digits rrggbb' });
    return z.NEVER;
  }
  const h = m[1].toLowerCase();
  return [0, 2, 4].map((i) => parseInt(h.slice(i, i + 2), 16)) as [number, number, number];
});

const L = PANORAMA_LIMITS;
/**
 * The fields of the view, as the query string spells them (all strings; transforms parse and normalise).
 * `satisfies`: exactly names.ts's VIEW_PARAMS and STYLE_PARAMS, no field more or less (the compiler checks).
 */
const viewFields = {
  datasets: DatasetList.describe(`dataset ids, comma-separated (at most ${L.maxDatasets}); drawn together, in the first one's CRS`),
  position: Position.describe('x,y,z of the eye (ODS: the centre of the eye circle), in the first dataset\'s CRS'),
  heading: num('heading', -1e6, 1e6, { step: 0.001 }).optional().describe('degrees clockwise from grid north (+y): the image centre looks along it; default 0'),
  projection: z.enum(PROJECTIONS, { error: 'projection must be equirect, cube or ods' }).optional().describe('default equirect'),
  width: int('width', 1, L.maxSide).optional().describe(`pixels (at most ${L.maxSide}; width·height at most ${L.maxPixels}); default 2048 equirect, 1536 cube, 2360 ods`),
  height: int('height', 1, L.maxSide).optional().describe('pixels; default 1024 equirect, 1024 cube (W/3 = H/2), 3200 ods (even: both eyes, left on top)'),
  layer: z.enum(PANORAMA_LAYERS, { error: 'layer must be color, depth or id' }).optional().describe('color (an image), depth (float32 metres from the eye, gzip) or id (uint32 point ids, gzip); default color'),
  style: z.enum(STYLES, { error: `style must be one of ${STYLES.join(', ')}` }).optional().describe('colour style; default rgb when every dataset has RGB, else elevation'),
  format: z.enum(IMAGE_FORMATS, { error: 'format must be jpeg, webp or png' }).optional().describe('image format of the color layer; default jpeg'),
  ramp: z.enum(RAMPS, { error: `ramp must be one of ${RAMPS.join(', ')}` }).optional().describe('colour ramp of the elevation, intensity and attribute styles; default viridis'),
  attr: z.string().max(200, 'attr is at most 200 characters').optional().describe('attribute style: a dimension (intensity, gps_time, an extra dimension) or <layer>.<attribute>; default intensity'),
  cls: z.string().max(200, 'cls is at most 200 characters').optional().describe('classification style: the class attribute, classification or <layer>.<attribute>'),
  hide: Classes.optional().describe('hidden classes, comma-separated'),
  vrange: Range('vrange').optional().describe('min,max of the attribute style\'s ramp'),
  irange: Range('irange').optional().describe('min,max of the intensity style\'s ramp'),
  zrange: Range('zrange').optional().describe('min,max of the elevation style\'s ramp'),
  clip: z.enum(['0', '1'], { error: 'clip must be 0 or 1' }).optional().describe('1: the attribute style hides values outside vrange'),
  shape: z.enum(SHAPES, { error: 'shape must be round or square' }).optional().describe('splat shape; default round'),
  size: num('size', 0, L.maxSize, { exclusiveLo: true, step: 0.001 }).optional().describe('splat size factor: diameter = size · node spacing / (distance · pixel angle); default 1'),
  edl: Edl.optional().describe('eye-dome lighting: 0 (off) or strength,radius; default 1,1.4'),
  ipd: num('ipd', 0, L.maxIpd, { step: 0.0001 }).optional().describe('ods: eye distance in metres; default 0.064'),
  budget: int('budget', 1, L.maxBudget).optional().describe(`most points drawn (at most ${L.maxBudget}); default from the angular resolution`),
  bg: Background.optional().describe('background colour rrggbb; default 16181d'),
  quality: int('quality', 1, 100).optional().describe('jpeg / webp quality; default 85'),
} satisfies Record<ViewParam | StyleParam, z.ZodType>;

const ViewObject = z.object(viewFields);
type RawView = z.output<typeof ViewObject>;

/** Fills the defaults, checks what involves more than one field; issues are named by the field at fault. */
function finish(v: RawView, ctx: { addIssue: z.RefinementCtx['addIssue'] }): PanoramaParams {
  const projection = v.projection ?? PANORAMA_DEFAULTS.projection;
  let { width, height } = v;
  if (width === undefined && height === undefined) [width, height] = DEFAULT_SIZES[projection];
  else if (height === undefined) height = projection === 'cube' ? Math.round(width! / 3) * 2 : projection === 'ods' ? 2 * Math.round((width! * 1600) / 2360) : Math.max(1, Math.round(width! / 2));
  else if (width === undefined) width = projection === 'cube' ? Math.round(height / 2) * 3 : projection === 'ods' ? Math.round((height * 2360) / 3200) : height * 2;
  const issue = (path: string, message: string) => ctx.addIssue({ code: 'custom', path: [path], message });
  if (width! < 1 || width! > L.maxSide) issue('width', `width must be an integer from 1 to ${L.maxSide} (${width} from height ${height})`);
  else if (height! < 1 || height! > L.maxSide) issue('height', `height must be an integer from 1 to ${L.maxSide} (${height} from width ${width})`);
  else if (width! * height! > L.maxPixels) issue('width', `width·height must be at most ${L.maxPixels} pixels (${width}×${height} = ${width! * height!})`);
  else if (projection === 'cube' && (width! % 3 !== 0 || height! % 2 !== 0 || width! / 3 !== height! / 2)) {
    issue('width', `a cube map is a 3×2 grid of square faces: width/3 must equal height/2 (${width}×${height}; e.g. 1536×1024)`);
  } else if (projection === 'ods' && height! % 2 !== 0) issue('height', `an ods panorama holds both eyes (left on top): height must be even (${height})`);
  const heading = v.heading === undefined ? PANORAMA_DEFAULTS.heading : round(((v.heading % 360) + 360) % 360, 0.001) % 360;
  return {
    datasets: v.datasets,
    position: v.position,
    heading,
    projection,
    width: width!,
    height: height!,
    layer: v.layer ?? PANORAMA_DEFAULTS.layer,
    style: v.style ?? null,
    format: v.format ?? PANORAMA_DEFAULTS.format,
    ramp: v.ramp ?? PANORAMA_DEFAULTS.ramp,
    attr: v.attr ?? PANORAMA_DEFAULTS.attr,
    cls: v.cls ?? PANORAMA_DEFAULTS.cls,
    hide: v.hide ?? [],
    vrange: v.vrange ?? null,
    irange: v.irange ?? null,
    zrange: v.zrange ?? null,
    clip: v.clip === '1',
    shape: v.shape ?? PANORAMA_DEFAULTS.shape,
    size: v.size ?? PANORAMA_DEFAULTS.size,
    edl: v.edl === undefined ? { ...PANORAMA_DEFAULTS.edl } : v.edl,
    // ipd only shapes ODS: another projection's key does not change with it.
    ipd: projection === 'ods' ? v.ipd ?? PANORAMA_DEFAULTS.ipd : 0,
    budget: v.budget ?? null,
    background: v.bg ?? (Background.parse(PANORAMA_DEFAULTS.bg) as [number, number, number]),
    quality: v.quality ?? PANORAMA_DEFAULTS.quality,
  };
}

/** `GET /api/panoramas`: the view, normalised. */
export const PanoramaQuery = ViewObject.transform(finish);

/** `GET /api/panoramas/pick`: the same view, and the pixel (column u, row v of the whole image). */
export const PickQuery = z.object({
  ...viewFields,
  u: int('u', 0, L.maxSide - 1).describe('pixel column of the whole image, 0 at the left'),
  v: int('v', 0, L.maxSide - 1).describe('pixel row of the whole image, 0 at the top (ods: the right eye from height/2)'),
}).transform((q, ctx) => {
  const { u, v, ...view } = q;
  const p = finish(view, ctx);
  if (u >= p.width) ctx.addIssue({ code: 'custom', path: ['u'], message: `u must be below the width (${p.width})` });
  if (v >= p.height) ctx.addIssue({ code: 'custom', path: ['v'], message: `v must be below the height (${p.height})` });
  return { ...p, u, v };
});
export type PickParams = PanoramaParams & { u: number; v: number };

/** `GET /api/panoramas/viewpoints`. */
export const ViewpointsQuery = z.object({
  datasets: viewFields.datasets,
  at: z.string().transform((s, ctx) => {
    const v = numbers(s, 2);
    if (!v) {
      ctx.addIssue({ code: 'custom', message: 'at must be 2 finite numbers x,y in the first dataset\'s CRS' });
      return z.NEVER;
    }
    return v as [number, number];
  }).optional().describe('x,y: the one viewpoint there (ground + eye height)'),
  spacing: num('spacing', 0, 1e7, { exclusiveLo: true, step: 0.001 }).optional().describe(`metres between viewpoints of the grid (the grid stays under ${L.maxViewpoints} viewpoints)`),
});

/** The box a position must fall in: the dataset's box grown by max(10 m, 10 % of its largest side). */
export function grownBox(min: readonly number[], max: readonly number[]): { min: number[]; max: number[] } {
  const side = Math.max(max[0] - min[0], max[1] - min[1], max[2] - min[2]);
  const g = Math.max(L.marginMetres, L.marginFraction * side);
  return { min: min.map((v) => v - g), max: max.map((v) => v + g) };
}

export function insideBox(p: readonly number[], box: { min: readonly number[]; max: readonly number[] }): boolean {
  return p.every((v, i) => v >= box.min[i] && v <= box.max[i]);
}

/** JSON with sorted object keys at every level: the canonical text a content key hashes. */
export function canonicalJson(v: unknown): string {
  if (Array.isArray(v)) return `[${v.map(canonicalJson).join(',')}]`;
  if (v && typeof v === 'object') {
    return `{${Object.keys(v).sort().filter((k) => (v as Record<string, unknown>)[k] !== undefined)
      .map((k) => `${JSON.stringify(k)}:${canonicalJson((v as Record<string, unknown>)[k])}`).join(',')}}`;
  }
  return JSON.stringify(v);
}
