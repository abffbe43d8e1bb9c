/** Types and fetch helpers for the tile service's HTTP API. */
import type { TileSource } from './core/protocol.ts';

export type Vec3 = [number, number, number];

export interface DatasetSummary {
  id: string; name: string; pointCount: number; nodeCount: number; depth: number; bytes: number;
  min: Vec3; max: Vec3; crs: { epsg?: number; wkt?: string }; frame: string; footprint: number[]; version: string;
}

export interface Dimension { name: string; type: string; min?: number | null; max?: number | null }

/** An attribute of a layer: `noData` is the value of points without a result ("NaN" for floats). */
export interface LayerAttribute { name: string; type: string; min: number | null; max: number | null; noData: number | 'NaN'; description?: string }

/** A per-point attribute layer of the dataset (pipeline results); `url` has a `{key}` placeholder. */
export interface LayerInfo { name: string; version: string; attributes: LayerAttribute[]; pointCount: number; nodeCount: number; url: string }

export interface DatasetInfo {
  id: string; name: string; version: string; pointCount: number; depth: number;
  min: Vec3; max: Vec3; scale: Vec3; offset: Vec3;
  cube: { min: Vec3; size: Vec3 };
  gridSize: number; dimensions: Dimension[]; crs: { epsg?: number; wkt?: string };
  layers?: LayerInfo[];
  urls: { hierarchy: string; node: string };
}

export interface HierarchyNode {
  key: string; numPoints: number; min: Vec3; max: Vec3; spacing: number; geometricError: number; childMask: number; byteSize: number;
}

export interface HierarchyPage { root: string; depth: number; nodes: HierarchyNode[]; more: string[] }

/** Credentials beyond the session cookie (which fetch sends by itself): a share link opened in this tab. */
export const auth = { share: null as string | null, csrf: null as string | null };
export const authHeaders = (): Record<string, string> => (auth.share ? { 'X-Vantage-Share': auth.share } : {});

async function getJson<T>(url: string): Promise<T> {
  const res = await fetch(url, { headers: authHeaders() });
  if (!res.ok) throw new Error(`GET ${url}: HTTP ${res.status}`);
  return (await res.json()) as T;
}

export const listDatasets = () => getJson<{ datasets: DatasetSummary[] }>('/api/datasets').then((r) => r.datasets);
export const getDataset = (id: string) => getJson<DatasetInfo>(`/api/datasets/${encodeURIComponent(id)}`);
export const getHierarchy = (info: DatasetInfo, root: string, depth = 4) =>
  getJson<HierarchyPage>(`${info.urls.hierarchy}?root=${root}&depth=${depth}`);
export const nodeUrl = (info: DatasetInfo, key: string) => new URL(info.urls.node.replace('{key}', key), location.href).href;
export const layerNodeUrl = (layer: LayerInfo, key: string) => new URL(layer.url.replace('{key}', key), location.href).href;

/** A layer's change regions (GeoJSON FeatureCollection), next to its node columns: `…/layers/{layer}/regions`. */
export const regionsUrl = (layer: LayerInfo) => new URL(layer.url.replace(/\/nodes\/\{key\}$/, '/regions'), location.href).href;
export const getRegions = (layer: LayerInfo) => getJson<import('./core/regions.ts').RegionCollection>(regionsUrl(layer));

/** The tile service as the viewer core's source of one dataset's hierarchy and payloads. */
export function httpSource(info: DatasetInfo): TileSource {
  return {
    hierarchy: (key) => getHierarchy(info, key, 4),
    nodeUrl: (key) => nodeUrl(info, key),
    layerUrl: (layer, key) => layerNodeUrl(layer, key),
    headers: authHeaders,
  };
}

/**
 * Attributes the viewer can colour by, with their value ranges (0..1 when none was recorded): the dataset's own
 * and every layer attribute, named `<layer>.<attribute>` (layer names never contain a dot).
 */
export function selectableAttributes(info: DatasetInfo): { name: string; min: number; max: number; layer?: LayerInfo; attribute?: LayerAttribute }[] {
  const out: { name: string; min: number; max: number; layer?: LayerInfo; attribute?: LayerAttribute }[] = [];
  for (const d of info.dimensions) out.push({ name: d.name, min: d.min ?? 0, max: d.max ?? 1 });
  for (const l of info.layers ?? []) {
    for (const a of l.attributes) out.push({ name: `${l.name}.${a.name}`, min: a.min ?? 0, max: a.max ?? 1, layer: l, attribute: a });
  }
  return out;
}

/** The layer and attribute a `<layer>.<attribute>` style name refers to (dataset attributes win). */
export function layerAttribute(info: DatasetInfo, name: string): { layer: LayerInfo; attribute: LayerAttribute } | undefined {
  if (info.dimensions.some((d) => d.name === name)) return undefined;
  const dot = name.indexOf('.');
  if (dot < 0) return undefined;
  const layer = info.layers?.find((l) => l.name === name.slice(0, dot));
  const attribute = layer?.attributes.find((a) => a.name === name.slice(dot + 1));
  return layer && attribute ? { layer, attribute } : undefined;
}

/** A workspace as a share link shows it (POST /api/share/open). */
export interface SharedWorkspace {
  workspace: { id: string; name: string; datasets: string[]; renderConfig: Record<string, unknown> };
  scope: 'view' | 'edit';
}

export async function openShare(token: string): Promise<SharedWorkspace> {
  // Signed in, the session cookie goes along (an edit link then joins the workspace): a POST with it needs the CSRF token.
  const csrf: Record<string, string> = auth.csrf ? { 'X-CSRF-Token': auth.csrf } : {};
  const res = await fetch('/api/share/open', { method: 'POST', headers: { 'Content-Type': 'application/json', ...csrf }, body: JSON.stringify({ token }) });
  if (!res.ok) throw new Error(res.status === 404 ? 'This share link is unknown, expired or revoked' : `HTTP ${res.status} opening the share link`);
  return res.json() as Promise<SharedWorkspace>;
}

/** An element of a workspace (annotation, measurement, selection, saved view). */
export interface WorkspaceElement { id: string; kind: 'annotation' | 'measurement' | 'selection' | 'view'; data: unknown; result?: unknown; version: number }

export const getWorkspace = (id: string) =>
  getJson<SharedWorkspace['workspace'] & { elements: WorkspaceElement[]; level: string; changeSeq: number }>(`/api/workspaces/${encodeURIComponent(id)}`);

/** The server ended the stream's access (`event: access.ended`, docs/api.md), or a reconnect was refused (`no_access`). */
export interface AccessEnded { code: string; message: string }

/** The viewer's one line for the user, by code; the server's message where the code is new to us. */
const ACCESS_ENDED: Record<string, string> = {
  session_ended: 'Your session ended',
  token_revoked: 'Your API token was revoked or has expired',
  user_disabled: 'Your account was disabled',
  link_revoked: 'This share link was revoked or has expired',
  access_removed: 'Your access to this workspace was removed',
  no_access: 'This workspace is no longer available to you',
};
export const accessEndedLine = (e: AccessEnded): string => ACCESS_ENDED[e.code] ?? e.message;

/** Answers to a reconnect that say the credentials no longer reach the workspace: asking again cannot help. */
const NO_ACCESS = new Set([401, 403, 404]);
/** Waits before reconnecting: 1 s after a stream that was open, doubling while connecting fails, 30 s at most. */
const RECONNECT_MS = 1000, RECONNECT_MAX_MS = 30_000;

interface SseEvent { id?: number; event?: string; data: string }

/** One `\n\n`-terminated block of a server-sent event stream (comments, e.g. keep-alives, give no data). */
function parseSse(block: string): SseEvent {
  const e: SseEvent = { data: '' };
  for (const line of block.split('\n')) {
    if (line.startsWith('id: ')) e.id = Number(line.slice(4));
    else if (line.startsWith('event: ')) e.event = line.slice(7);
    else if (line.startsWith('data: ')) e.data += line.slice(6);
  }
  return e;
}

/** Reads a stream's events until the server ends it. */
async function readSse(body: NonNullable<Response['body']>, on: (e: SseEvent) => void): Promise<void> {
  const reader = body.pipeThrough(new TextDecoderStream()).getReader();
  let buf = '';
  for (;;) {
    const { value, done } = await reader.read();
    if (done) return;
    buf += value;
    let i: number;
    while ((i = buf.indexOf('\n\n')) >= 0) { on(parseSse(buf.slice(0, i))); buf = buf.slice(i + 2); }
  }
}

/**
 * Follow a workspace's change stream (server-sent events over fetch, so that the share-link header goes
 * along; EventSource cannot send headers). Reconnects after a drop, resuming after the last event seen, with
 * backoff while the server is away (it says `server_stopping` when it closes). When the credentials end
 * (`access.ended` with any other code, or a reconnect answered 401/403/404) it stops and calls `onEnded`:
 * reconnecting could only be refused.
 */
export function followWorkspace(
  id: string, since: number, onEvent: (e: { type: string; element?: WorkspaceElement }) => void, onEnded: (e: AccessEnded) => void = () => {},
): () => void {
  let stopped = false, last = since, failures = 0;
  const ctrl = new AbortController();
  /** One connection, until the server ends it; why access ended, if it did. */
  const connect = async (): Promise<AccessEnded | null> => {
    const res = await fetch(`/api/workspaces/${encodeURIComponent(id)}/events${last >= 0 ? `?since=${last}` : ''}`, { headers: authHeaders(), signal: ctrl.signal });
    if (NO_ACCESS.has(res.status)) return { code: 'no_access', message: `HTTP ${res.status}` };
    if (!res.ok || !res.body) throw new Error(`HTTP ${res.status}`);
    failures = 0;
    let ended: AccessEnded | null = null;
    await readSse(res.body, (e) => {
      if (e.id !== undefined) last = e.id;
      if (e.event === 'access.ended') ended = JSON.parse(e.data) as AccessEnded;
      else if (e.data) onEvent(JSON.parse(e.data));
    });
    return ended;
  };
  const run = async (): Promise<void> => {
    while (!stopped) {
      const ended = await connect().catch(() => null);
      if (stopped) return;
      if (ended && ended.code !== 'server_stopping') { stopped = true; onEnded(ended); return; }
      await new Promise((r) => setTimeout(r, Math.min(RECONNECT_MAX_MS, RECONNECT_MS * 2 ** failures++)));
    }
  };
  void run();
  return () => { stopped = true; ctrl.abort(); };
}
