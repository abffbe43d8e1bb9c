/** Types and fetch helpers for the tile service's HTTP API. */
export type Vec3 = [number, number, number];

export interface DatasetSummary {
  id: string; name: string; pointCount: number; nodeCount: number; depth: number; bytes: number;
  min: Vec3; max: Vec3; crs: { epsg?: number; wkt?: string }; frame: string; footprint: number[]; version: string;
}

export interface Dimension { name: string; type: string; min?: number; max?: number }

export interface DatasetInfo {
  id: string; name: string; version: string; pointCount: number; depth: number;
  min: Vec3; max: Vec3; scale: Vec3; offset: Vec3;
  cube: { min: Vec3; size: Vec3 };
  gridSize: number; dimensions: Dimension[]; crs: { epsg?: number; wkt?: string };
  urls: { hierarchy: string; node: string };
}

export interface HierarchyNode {
  key: string; numPoints: number; min: Vec3; max: Vec3; spacing: number; geometricError: number; childMask: number; byteSize: number;
}

export interface HierarchyPage { root: string; depth: number; nodes: HierarchyNode[]; more: string[] }

async function getJson<T>(url: string): Promise<T> {
  const res = await fetch(url);
  if (!res.ok) throw new Error(`GET ${url}: HTTP ${res.status}`);
  return (await res.json()) as T;
}

export const listDatasets = () => getJson<{ datasets: DatasetSummary[] }>('/api/datasets').then((r) => r.datasets);
export const getDataset = (id: string) => getJson<DatasetInfo>(`/api/datasets/${encodeURIComponent(id)}`);
export const getHierarchy = (info: DatasetInfo, root: string, depth = 4) =>
  getJson<HierarchyPage>(`${info.urls.hierarchy}?root=${root}&depth=${depth}`);
export const nodeUrl = (info: DatasetInfo, key: string) => new URL(info.urls.node.replace('{key}', key), location.href).href;
