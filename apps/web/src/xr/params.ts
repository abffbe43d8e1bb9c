/**
 * The headset viewer's URL: the thin viewer's hash parameters (`#ds=` or `#ws=`, `share=`, `pos=`, `heading=`,
 * the style names of the panorama API) and the API queries made from them. The style parameters go to the
 * server verbatim: the API's names are the hash's names, and the server (packages/panorama/src/params.ts) owns
 * their defaults and their validation, so this page keeps no second copy of either.
 */

export type Vec3 = [number, number, number];

/** Hash names passed through to `GET /api/panoramas` as they are (docs/api.md, "Panoramas"). */
export const STYLE_PARAMS = ['style', 'ramp', 'attr', 'cls', 'hide', 'vrange', 'irange', 'zrange', 'clip', 'shape', 'size', 'edl', 'ipd', 'budget', 'bg', 'quality', 'width', 'height', 'format'] as const;

export interface XrHash {
  ds: string[]; ws: string | null; share: string | null;
  pos: Vec3 | null; heading: number;
  /** The style parameters present in the hash, in the API's names. */
  style: Record<string, string>;
  /** The hash as it came (the phone viewer opens with the same). */
  raw: string;
}

export class HashError extends Error {}

export function parseHash(hash: string): XrHash {
  const raw = hash.replace(/^#/, '');
  const p = new URLSearchParams(raw);
  const ds = (p.get('ds') ?? '').split(',').map((s) => s.trim()).filter(Boolean);
  let pos: Vec3 | null = null;
  if (p.has('pos')) {
    const v = (p.get('pos') ?? '').split(',').map(Number);
    if (v.length !== 3 || !v.every(Number.isFinite)) throw new HashError('pos: expected three numbers x,y,z');
    pos = v as Vec3;
  }
  let heading = 0;
  if (p.has('heading')) {
    heading = Number(p.get('heading'));
    if (!Number.isFinite(heading)) throw new HashError('heading: expected a number of degrees');
  }
  const style: Record<string, string> = {};
  for (const k of STYLE_PARAMS) { const v = p.get(k); if (v !== null && v !== '') style[k] = v; }
  return { ds, ws: p.get('ws'), share: p.get('share'), pos, heading, style, raw };
}

/** The view parameters of one panorama: what both the image and a pick are asked with. */
export function viewQuery(datasets: string[], position: Vec3, heading: number, style: Record<string, string>): URLSearchParams {
  const q = new URLSearchParams();
  q.set('datasets', datasets.join(','));
  // millimetres: what a viewpoint's position means; fewer digits keep equal views on one cache entry
  q.set('position', position.map((x) => x.toFixed(3)).join(','));
  q.set('heading', String(heading));
  q.set('projection', 'ods');
  for (const [k, v] of Object.entries(style)) q.set(k, v);
  return q;
}

export const panoramaUrl = (q: URLSearchParams): string => `/api/panoramas?${q}`;
export function pickUrl(q: URLSearchParams, u: number, v: number): string {
  const p = new URLSearchParams(q);
  p.delete('format'); p.delete('quality');
  p.set('u', String(u)); p.set('v', String(v));
  return `/api/panoramas/pick?${p}`;
}
export const viewpointsUrl = (datasets: string[]): string => `/api/panoramas/viewpoints?datasets=${encodeURIComponent(datasets.join(','))}`;

/** The phone viewer with the same hash (what a browser without a headset is sent to). */
export const thinUrl = (raw: string): string => `/thin${raw ? `#${raw}` : ''}`;
