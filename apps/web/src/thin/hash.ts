/**
 * The phone viewer's URL state: the thin pages' link (../panorama/link.ts: `ds=` | `ws=` | `share=`, `pos=`,
 * `heading=`, the API's style names) and the page's own look, `pitch=` and `fov=` (vertical, degrees). Written
 * back with replaceState as the user moves, so a copied link reopens the same view.
 */
import { formatLink, linkNumber, parseLink, type PanoramaLink } from '../panorama/link.ts';
import { clampFov, clampPitch } from './camera.ts';

export interface ThinState extends PanoramaLink { pitch: number; fov: number }

export const DEFAULT_FOV = 70;

/** The state a hash names; `problems` lists what was left out (shown to the user, the page goes on). */
export function parseHash(hash: string): { state: ThinState; problems: string[] } {
  const { link, params, problems } = parseLink(hash);
  const pitch = clampPitch(linkNumber(params, 'pitch', 0, problems, 'a number of degrees'));
  const fov = clampFov(linkNumber(params, 'fov', DEFAULT_FOV, problems, 'a number of degrees'));
  return { state: { ...link, pitch, fov }, problems };
}

export const formatHash = (s: ThinState): string => formatLink(s, { pitch: s.pitch, fov: s.fov });
