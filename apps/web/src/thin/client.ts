/**
 * The phone viewer's requests: panoramas (always mono equirect; fetched with fetch() so that a share link's
 * header goes along, decoded off the main thread by createImageBitmap), picks and viewpoints. Never a node
 * payload: the server draws the points.
 */
import { authHeaders } from '../api.ts';
import type { V3 } from './camera.ts';

/** The style parameters a link may carry, passed to the API under the same names (docs/api.md, Panoramas). */
export const STYLE_KEYS = ['style', 'ramp', 'attr', 'cls', 'hide', 'vrange', 'irange', 'zrange', 'clip', 'shape', 'size', 'edl', 'budget', 'bg', 'quality', 'format'] as const;

/** What a panorama request names besides its size. */
export interface PanoramaQuery { datasets: string[]; position: V3; style: Record<string, string> }

/** The server's error, as the user reads it: its message (never a stack), or the status. */
export class ApiError extends Error {
  constructor(readonly status: number, readonly code: string, message: string) { super(message); }
}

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

const fmt = (v: number) => String(Math.round(v * 1000) / 1000);

/** Query string of a mono equirect panorama W × H at the query's position (heading 0: the client turns the image). */
export function panoramaParams(q: PanoramaQuery, width: number, height: number): URLSearchParams {
  const p = new URLSearchParams();
  p.set('datasets', q.datasets.join(','));
  p.set('position', q.position.map(fmt).join(','));
  p.set('heading', '0');
  p.set('projection', 'equirect');
  p.set('width', String(width));
  p.set('height', String(height));
  for (const [k, v] of Object.entries(q.style)) p.set(k, v);
  return p;
}

const qs = (p: URLSearchParams) => p.toString().replace(/%2C/g, ',');

export const panoramaUrl = (q: PanoramaQuery, width: number, height: number): string =>
  new URL(`/api/panoramas?${qs(panoramaParams(q, width, height))}`, location.href).href;

/** A panorama's image, decoded; `url` the content-addressed address the server sent us to. */
export async function fetchPanorama(url: string, signal: AbortSignal): Promise<{ image: ImageBitmap; url: string }> {
  const res = await fetch(url, { headers: authHeaders(), signal });
  if (!res.ok) throw await failure(res, 'Panorama');
  const blob = await res.blob();
  const image = await createImageBitmap(blob, { premultiplyAlpha: 'none', colorSpaceConversion: 'none' });
  return { image, url: res.url };
}

export interface PickedPoint { dataset: string; node: string; index: number; position: V3; distance: number; attributes: Record<string, number | null> }

/** The point under pixel (u, v) of the panorama that `params` names, or null. */
export async function pick(params: URLSearchParams, u: number, v: number, signal?: AbortSignal): Promise<PickedPoint | null> {
  const p = new URLSearchParams(params);
  p.set('u', String(u)); p.set('v', String(v));
  const res = await fetch(`/api/panoramas/pick?${qs(p)}`, { headers: authHeaders(), signal });
  if (!res.ok) throw await failure(res, 'Pick');
  return ((await res.json()) as { point: PickedPoint | null }).point;
}

export interface Viewpoints { crs: string | null; bounds: [number, number, number, number]; viewpoints: { position: V3; ground: number }[] }

/** The datasets' viewpoints (a grid where there are points), or with `at` the one viewpoint at that x, y. */
export async function viewpoints(datasets: string[], at?: [number, number]): Promise<Viewpoints> {
  const p = new URLSearchParams({ datasets: datasets.join(',') });
  if (at) p.set('at', at.map(fmt).join(','));
  const res = await fetch(`/api/panoramas/viewpoints?${qs(p)}`, { headers: authHeaders() });
  if (!res.ok) throw await failure(res, 'Viewpoints');
  return (await res.json()) as Viewpoints;
}
