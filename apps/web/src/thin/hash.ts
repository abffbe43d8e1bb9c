/**
 * The phone viewer's URL state: `#ds=<id>[,<id>]` or `#ws=<workspace>` or `#share=<token>`, `pos=x,y,z`,
 * `heading=`, `pitch=`, `fov=` (vertical, degrees) and the style parameters under the API's names. Written
 * back with replaceState as the user moves, so a copied link reopens the same view.
 */
import { clampFov, clampPitch, wrap360, type V3 } from './camera.ts';
import { STYLE_KEYS } from './client.ts';

export interface ThinState {
  ds: string[]; ws: string | null; share: string | null;
  pos: V3 | null; heading: number; pitch: number; fov: number;
  style: Record<string, string>;
}

export const DEFAULT_FOV = 70;

/** Numbers of a comma list, or null when any is not a finite number. */
function numbers(s: string | null, n: number): number[] | null {
  if (s === null) return null;
  const v = s.split(',').map((x) => (x.trim() === '' ? NaN : Number(x)));
  return v.length === n && v.every(Number.isFinite) ? v : null;
}

/** The state a hash names; `problems` lists what was left out (shown to the user, the page goes on). */
export function parseHash(hash: string): { state: ThinState; problems: string[] } {
  const p = new URLSearchParams(hash.replace(/^#/, ''));
  const problems: string[] = [];
  const num = (k: string, d: number): number => {
    if (!p.has(k)) return d;
    const v = numbers(p.get(k), 1);
    if (!v) { problems.push(`${k}: not a number`); return d; }
    return v[0];
  };
  const pos = numbers(p.get('pos'), 3);
  if (p.has('pos') && !pos) problems.push('pos: three numbers x,y,z are needed');
  const style: Record<string, string> = {};
  for (const k of STYLE_KEYS) { const v = p.get(k); if (v !== null && v !== '') style[k] = v; }
  return {
    state: {
      ds: (p.get('ds') ?? '').split(',').map((s) => s.trim()).filter(Boolean),
      ws: p.get('ws') || null, share: p.get('share') || null,
      pos: pos as V3 | null,
      heading: wrap360(num('heading', 0)), pitch: clampPitch(num('pitch', 0)), fov: clampFov(num('fov', DEFAULT_FOV)),
      style,
    },
    problems,
  };
}

export function formatHash(s: ThinState): string {
  const p = new URLSearchParams();
  if (s.share) p.set('share', s.share);
  else if (s.ws) p.set('ws', s.ws);
  else p.set('ds', s.ds.join(','));
  if (s.pos) p.set('pos', s.pos.map((v) => v.toFixed(2)).join(','));
  p.set('heading', s.heading.toFixed(1));
  p.set('pitch', s.pitch.toFixed(1));
  p.set('fov', s.fov.toFixed(1));
  for (const [k, v] of Object.entries(s.style)) p.set(k, v);
  return '#' + p.toString().replace(/%2C/g, ',');
}
