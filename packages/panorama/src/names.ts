/**
 * The plain part of the panorama API (`GET /api/panoramas`, `/pick`, `/viewpoints`): its parameter names,
 * projections, limits and defaults, and the query string a client sends. No zod and no Node API here, so the
 * phone and headset pages (apps/web/src/panorama/link.ts) take these without the validation; params.ts builds
 * its zod schemas over exactly these names and re-exports everything below.
 */
import type { RampName, StyleName } from '@vantage/styles';
import { DEFAULT_IPD } from './projection.ts';

export const PROJECTIONS = ['equirect', 'cube', 'ods'] as const;
export type Projection = (typeof PROJECTIONS)[number];
export const PANORAMA_LAYERS = ['color', 'depth', 'id'] as const;
export type PanoramaLayer = (typeof PANORAMA_LAYERS)[number];
export const IMAGE_FORMATS = ['jpeg', 'webp', 'png'] as const;
export type ImageFormat = (typeof IMAGE_FORMATS)[number];
export const SHAPES = ['round', 'square'] as const;

/** Where the eye is and which way the picture faces, how big it is and which buffer: the view proper. */
export const VIEW_PARAMS = ['datasets', 'position', 'heading', 'projection', 'width', 'height', 'layer'] as const;
/**
 * The style parameters that mean the same in the thick viewer's hash (apps/web/src/state.ts `formatView`):
 * a link from the viewer to the thin pages carries these as they are.
 */
export const VIEWER_STYLE_PARAMS = ['style', 'ramp', 'attr', 'cls', 'hide', 'vrange', 'irange', 'zrange', 'clip'] as const;
/** Every parameter that shapes the picture besides the view; a thin page's link passes them to the API verbatim. */
export const STYLE_PARAMS = [...VIEWER_STYLE_PARAMS, 'shape', 'size', 'edl', 'ipd', 'budget', 'bg', 'quality', 'format'] as const;
export type ViewParam = (typeof VIEW_PARAMS)[number];
export type StyleParam = (typeof STYLE_PARAMS)[number];

/** The most a request may ask for: every render is bounded by these (memory ~ 11 bytes per pixel, time ~ budget). */
export const PANORAMA_LIMITS = {
  /** Width and height, each. */
  maxSide: 8192,
  /** width · height: 2^24 (4096², or a 2360 × 3200 ODS pair). */
  maxPixels: 2 ** 24,
  /** Points drawn. */
  maxBudget: 30_000_000,
  /** Datasets drawn together. */
  maxDatasets: 16,
  /** Splat size factor (`size`). */
  maxSize: 16,
  /** Eye distance of ODS, metres. */
  maxIpd: 1,
  maxEdlStrength: 10,
  maxEdlRadius: 8,
  /** The position must lie in some drawn dataset's box grown by max(marginMetres, marginFraction · its largest side). */
  marginMetres: 10,
  marginFraction: 0.1,
  /** Viewpoints answered by /viewpoints (its `spacing` must keep the grid under this). */
  maxViewpoints: 10_000,
} as const;

/** Default width × height per projection (ODS: both eyes, left on top, at the seed's 2360 × 3200). */
export const DEFAULT_SIZES: Readonly<Record<Projection, readonly [number, number]>> = {
  equirect: [2048, 1024],
  cube: [1536, 1024],
  ods: [2360, 3200],
};

export const PANORAMA_DEFAULTS = {
  heading: 0,
  projection: 'equirect' as Projection,
  layer: 'color' as PanoramaLayer,
  format: 'jpeg' as ImageFormat,
  /** When the query names none: rgb if every dataset drawn has RGB, else elevation (`defaultStyle`). */
  style: null,
  ramp: 'viridis' as RampName,
  attr: 'intensity',
  cls: 'classification',
  shape: 'round' as const,
  size: 1,
  edl: { strength: 1, radius: 1.4 },
  ipd: DEFAULT_IPD,
  quality: 85,
  /** The thick viewer's background (apps/web/src/viewer.ts BACKGROUND). */
  bg: '16181d',
} as const;

/** A view as the routes hand it on: every parameter parsed, normalised and defaulted (params.ts `PanoramaQuery`). */
export interface PanoramaParams {
  datasets: string[];
  position: [number, number, number];
  heading: number;
  projection: Projection;
  width: number;
  height: number;
  layer: PanoramaLayer;
  /** null: the default for the datasets (`defaultStyle`), resolved by the route. */
  style: StyleName | null;
  format: ImageFormat;
  ramp: RampName;
  attr: string;
  cls: string;
  hide: number[];
  vrange: [number, number] | null;
  irange: [number, number] | null;
  zrange: [number, number] | null;
  clip: boolean;
  shape: 'round' | 'square';
  size: number;
  edl: { strength: number; radius: number } | null;
  ipd: number;
  /** null: the renderer's default for the view. */
  budget: number | null;
  background: [number, number, number];
  quality: number;
}

/** A value of `panoramaSearch`: typed (numbers, lists, edl, clip) or already the query's text (a link's). */
export type SearchValue = string | number | boolean | readonly (string | number)[] | { strength: number; radius: number } | null | undefined;
/** What a query names: the datasets and the position, and any other view, style or pixel (u, v) parameter. */
export type PanoramaSearch = { datasets: readonly string[]; position: readonly (string | number)[] }
  & { [K in Exclude<ViewParam, 'datasets' | 'position'> | StyleParam | 'u' | 'v']?: SearchValue };

/** What the clients send: a view as the query string of /api/panoramas (and /pick with u, v); unset fields are left out. */
export function panoramaSearch(p: PanoramaSearch): string {
  const q = new URLSearchParams();
  for (const [k, v] of Object.entries(p) as [string, SearchValue][]) {
    if (v === undefined || v === null) {
      if (k === 'edl' && v === null) q.set('edl', '0');
      continue;
    }
    if (k === 'edl' && typeof v === 'object' && !Array.isArray(v)) q.set('edl', `${(v as { strength: number }).strength},${(v as { radius: number }).radius}`);
    else if (k === 'clip' && typeof v === 'boolean') { if (v) q.set('clip', '1'); }
    else if (Array.isArray(v)) q.set(k, v.join(','));
    else q.set(k, String(v));
  }
  return q.toString().replace(/%2C/g, ',');
}
