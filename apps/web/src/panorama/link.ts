/**
 * The link of the thin pages (/thin, /xr) and the API queries made from it: one home for both pages and for the
 * main viewer's "Panorama" link. Hash: `#ds=<id>[,<id>…]` or `#ws=<workspace>` or `#share=<token>`, `pos=x,y,z`,
 * `heading=<deg>` and the panorama API's style names (`@vantage/panorama/names` STYLE_PARAMS), passed to the
 * server verbatim: the server owns their defaults and their validation, so no page keeps a second copy. A page
 * adds its own look (the phone viewer's `pitch`, `fov`) through `linkNumber` and `formatLink`'s `look`.
 */
import { STYLE_PARAMS, panoramaSearch, type Projection, type StyleParam } from '@vantage/panorama/names';
import type { Vec3 } from '../api.ts';

/** Style parameters of a link, in the API's names (and, for the headset, its image `width` / `height`). */
export type LinkStyle = Partial<Record<StyleParam | 'width' | 'height', string>>;

export interface PanoramaLink {
  ds: string[]; ws: string | null; share: string | null;
  pos: Vec3 | null;
  /** Compass degrees clockwise from grid north (+y), in [0, 360). */
  heading: number;
  style: LinkStyle;
}

/** Degrees into [0, 360). */
export const wrap360 = (d: number): number => (d >= 0 && d < 360 ? d : ((d % 360) + 360) % 360);

/** The compass heading ([0, 360), clockwise from +y) and the elevation (degrees, + up) a world direction looks along. */
export function compassLook(d: readonly number[]): { heading: number; pitch: number } {
  return { heading: wrap360((Math.atan2(d[0], d[1]) * 180) / Math.PI), pitch: (Math.atan2(d[2], Math.hypot(d[0], d[1])) * 180) / Math.PI };
}

/** Numbers of a comma list, or null when there are not `n` or any is not a finite number. */
function numbers(s: string | null, n: number): number[] | null {
  if (s === null) return null;
  const v = s.split(',').map((x) => (x.trim() === '' ? NaN : Number(x)));
  return v.length === n && v.every(Number.isFinite) ? v : null;
}

/** A number of the link, or `fallback` (and a line in `problems`) when it is there but not a number. */
export function linkNumber(params: URLSearchParams, key: string, fallback: number, problems: string[], what = 'a number'): number {
  if (!params.has(key)) return fallback;
  const v = numbers(params.get(key), 1);
  if (!v) { problems.push(`${key}: expected ${what}`); return fallback; }
  return v[0];
}

/**
 * The link a hash names. `problems` lists what was left out, each naming the parameter (the phone viewer shows
 * them and goes on; the headset viewer refuses the link). `keys`: the style names the page passes on.
 */
export function parseLink(hash: string, keys: readonly string[] = STYLE_PARAMS): { link: PanoramaLink; params: URLSearchParams; problems: string[] } {
  const params = new URLSearchParams(hash.replace(/^#/, ''));
  const problems: string[] = [];
  const pos = numbers(params.get('pos'), 3);
  if (params.has('pos') && !pos) problems.push('pos: expected three numbers x,y,z');
  const style: Record<string, string> = {};
  for (const k of keys) { const v = params.get(k); if (v !== null && v !== '') style[k] = v; }
  return {
    link: {
      ds: (params.get('ds') ?? '').split(',').map((s) => s.trim()).filter(Boolean),
      ws: params.get('ws') || null, share: params.get('share') || null,
      pos: pos as Vec3 | null,
      heading: wrap360(linkNumber(params, 'heading', 0, problems, 'a number of degrees')),
      style: style as LinkStyle,
    },
    params,
    problems,
  };
}

/** The hash of a link (`#…`); `look` are the page's own numbers after the heading (pitch, fov: one decimal). */
export function formatLink(l: PanoramaLink, look: Record<string, number> = {}): string {
  const p = new URLSearchParams();
  if (l.share) p.set('share', l.share);
  else if (l.ws) p.set('ws', l.ws);
  else p.set('ds', l.ds.join(','));
  // centimetres: a link names a place to stand, not a point
  if (l.pos) p.set('pos', l.pos.map((v) => v.toFixed(2)).join(','));
  p.set('heading', l.heading.toFixed(1));
  for (const [k, v] of Object.entries(look)) p.set(k, v.toFixed(1));
  for (const [k, v] of Object.entries(l.style)) if (v !== undefined) p.set(k, v);
  return '#' + p.toString().replace(/%2C/g, ',');
}

/** The phone viewer at a link (`hash` with or without its `#`). */
export const thinUrl = (hash: string): string => `/thin${hash.replace(/^#/, '') ? `#${hash.replace(/^#/, '')}` : ''}`;

/** One panorama as the API is asked for it (the image and its picks take the same view). */
export interface ViewRequest {
  datasets: readonly string[]; position: Vec3; heading: number; projection: Projection;
  width?: number; height?: number;
  style: LinkStyle;
}

/** Millimetres: what a viewpoint's position means; fewer digits keep equal views on one cache entry. */
const mm = (v: number): string => String(Math.round(v * 1000) / 1000);

/** The query string of a view (`@vantage/panorama/names` panoramaSearch); the link's style last, as it came. */
export const viewSearch = (v: ViewRequest): string => panoramaSearch({
  datasets: v.datasets, position: v.position.map(mm), heading: v.heading, projection: v.projection, width: v.width, height: v.height, ...v.style,
});

export const panoramaUrl = (search: string): string => new URL(`/api/panoramas?${search}`, location.href).href;

/** The pick of pixel (u, v) of the panorama `search` names (the encoding parameters change no pick). */
export function pickUrl(search: string, u: number, v: number): string {
  const p = new URLSearchParams(search);
  p.delete('format'); p.delete('quality');
  p.set('u', String(u)); p.set('v', String(v));
  return `/api/panoramas/pick?${p.toString().replace(/%2C/g, ',')}`;
}

/** The datasets' viewpoints, or with `at` the one viewpoint at that x, y. */
export function viewpointsUrl(datasets: readonly string[], at?: [number, number]): string {
  const p = new URLSearchParams({ datasets: datasets.join(',') });
  if (at) p.set('at', at.map(mm).join(','));
  return `/api/panoramas/viewpoints?${p.toString().replace(/%2C/g, ',')}`;
}
