/**
 * What the thin pages (/thin, /xr) ask the server, one home for both: panorama images (fetch() so that a share
 * link's header goes along and the 303 to the content-addressed image is followed; decoded off the main thread
 * by createImageBitmap), picks, viewpoints, the datasets a link names, and the API's errors as a user reads
 * them. Never a node payload: the server draws the points.
 */
import { auth, authHeaders, getWorkspace, openShare, type Vec3, type WorkspaceElement } from '../api.ts';
import { pickUrl, viewpointsUrl, type LinkStyle, type PanoramaLink } from './link.ts';

/** The server's error, as the user reads it: its message (never a stack), or the status. */
export class ApiError extends Error {
  constructor(readonly status: number, readonly code: string, message: string) { super(message); }
}

/** `what: <the API's error.message>` (its `{ error: { code, message } }`), else the status. */
async function failure(res: Response, what: string): Promise<ApiError> {
  let code = `http_${res.status}`, message = `${what}: HTTP ${res.status}`;
  try {
    const b = (await res.json()) as { error?: { code?: string; message?: string } };
    if (b.error?.code) code = b.error.code;
    if (b.error?.message) message = `${what}: ${b.error.message}`;
  } catch { /* not JSON: the status says it */ }
  if (code === 'dataset_not_found') message = `${what}: no such dataset, or you may not see it`;
  return new ApiError(res.status, code, message);
}

export async function getJson<T>(url: string, what: string, signal?: AbortSignal): Promise<T> {
  const res = await fetch(url, { headers: authHeaders(), signal });
  if (!res.ok) throw await failure(res, what);
  return (await res.json()) as T;
}

/**
 * A panorama image, decoded as the server drew it (no premultiplying, no colour conversion: a pixel keeps the
 * value the server wrote); `blob` the encoded image, `url` the content-addressed address the server sent us to.
 */
export async function fetchPanorama(url: string, signal?: AbortSignal): Promise<{ image: ImageBitmap; blob: Blob; url: string }> {
  const res = await fetch(url, { headers: authHeaders(), signal });
  if (!res.ok) throw await failure(res, 'Panorama');
  const blob = await res.blob();
  const image = await createImageBitmap(blob, { premultiplyAlpha: 'none', colorSpaceConversion: 'none' });
  return { image, blob, url: res.url };
}

export interface PickedPoint { dataset: string; node: string; index: number; position: Vec3; distance: number; attributes: Record<string, number | null> }

/** The point under pixel (u, v) of the panorama `search` names, or null. */
export const fetchPick = (search: string, u: number, v: number, signal?: AbortSignal): Promise<PickedPoint | null> =>
  getJson<{ point: PickedPoint | null }>(pickUrl(search, u, v), 'Pick', signal).then((r) => r.point);

const value = (v: number | null): string => (v === null ? '–' : Number.isInteger(v) ? String(v) : v.toFixed(Math.abs(v) >= 1000 ? 2 : 3));

/** A picked point as (name, text) rows: dataset, position, distance, then its attributes (x, y, z once). */
export const pickRows = (p: PickedPoint): [string, string][] => [
  ['dataset', p.dataset],
  ['x, y, z', p.position.map((v) => v.toFixed(3)).join(', ')],
  ['distance', `${p.distance.toFixed(2)} m`],
  ...Object.entries(p.attributes).filter(([k]) => !['X', 'Y', 'Z', 'x', 'y', 'z'].includes(k)).map(([k, v]): [string, string] => [k, value(v)]),
];

export interface Viewpoint { position: Vec3; ground: number }
export interface Viewpoints { crs: string | null; bounds: [number, number, number, number]; viewpoints: Viewpoint[] }

/** The datasets' viewpoints (a grid where there are points), or with `at` the one viewpoint at that x, y. */
export const fetchViewpoints = (datasets: readonly string[], at?: [number, number]): Promise<Viewpoints> =>
  getJson<Viewpoints>(viewpointsUrl(datasets, at), 'Viewpoints');

export interface LinkWorkspace { id: string; elements: WorkspaceElement[]; changeSeq: number; renderConfig: Record<string, unknown> }

/**
 * The datasets a link names: a share link's workspace (its token then goes along with every request), a
 * workspace's, or `ds=`; null when it names none (each page decides what then).
 */
export async function linkDatasets(l: PanoramaLink): Promise<{ ids: string[]; workspace?: LinkWorkspace } | null> {
  if (l.share) {
    auth.share = l.share;
    const s = await openShare(l.share);
    const full = await getWorkspace(s.workspace.id);
    return { ids: s.workspace.datasets, workspace: full };
  }
  if (l.ws) {
    const full = await getWorkspace(l.ws);
    return { ids: full.datasets, workspace: full };
  }
  return l.ds.length ? { ids: l.ds } : null;
}

/** The workspace's style where the link sets none (its render configuration, as the owner left it). */
export function workspaceStyle(style: LinkStyle, rc: Record<string, unknown> = {}): void {
  if (!style.style && typeof rc.style === 'string') {
    style.style = rc.style;
    if (typeof rc.attribute === 'string' && rc.style === 'attribute') style.attr ??= rc.attribute;
    if (typeof rc.ramp === 'string') style.ramp ??= rc.ramp;
  }
  if (!style.hide && Array.isArray(rc.hiddenClasses) && rc.hiddenClasses.length) style.hide = rc.hiddenClasses.join(',');
}
