/** The JSON documents of the tile API (see docs/api.md): what the routes answer, built from catalog rows. */
import { crsShortName, crsUnits, type DatasetMeta, type LayerMeta, type NodeRecord } from '@vantage/store';

/** Content type of node payloads of a dataset whose codec is e.g. 'vpc2+br' (the payload format, then the compression). */
export const nodeContentType = (codec: string): string => `application/vnd.vantage.${codec.split('+')[0]}`;
export const LAYER_CONTENT_TYPE = 'application/vnd.vantage.vpl1';

/** Node metadata as the API shows it (hierarchy pages and queries). */
export interface ApiNode {
  key: string; numPoints: number; min: number[]; max: number[]; spacing: number; geometricError: number; childMask: number; byteSize: number;
}
export const apiNode = (n: NodeRecord): ApiNode => ({
  key: n.key, numPoints: n.numPoints, min: n.min, max: n.max, spacing: n.spacing,
  geometricError: n.geometricError, childMask: n.childMask, byteSize: n.byteSize,
});

export const versionOf = (meta: DatasetMeta): string => meta.dir.slice(meta.dir.indexOf('@') + 1);

/** The XY extent's area in m², or null without a CRS whose horizontal unit is known to be linear (metres, feet). */
const areas = new Map<string, number | null>();
export function areaM2(d: DatasetMeta): number | null {
  let a = areas.get(d.dir);
  if (a === undefined) {
    const u = crsUnits(d.crs as Parameters<typeof crsUnits>[0]).horizontal;
    const known = (!!d.crs.wkt || !!d.crs.epsg) && u.known;
    a = known ? (d.max[0] - d.min[0]) * (d.max[1] - d.min[1]) * u.metres * u.metres : null;
    areas.set(d.dir, a);
  }
  return a;
}

/** URL of a dataset version's thumbnail (the version in the query: a new ingest is a new URL), or null without one. */
export const thumbnailUrl = (d: DatasetMeta): string | null => (d.thumbnail ? `/api/datasets/${d.id}/thumbnail?v=${versionOf(d)}` : null);

/**
 * A dataset in `GET /api/datasets`: the tile fields, and the library's (owner, CRS short name in crs.name,
 * area, points, thumbnail, createdAt). `owner` and `public` come from the server's rights; without access
 * control every dataset is visible to anyone, so it is public and has no owner.
 */
export function datasetSummary(d: DatasetMeta, owner: { id: string; name: string } | null = null, isPublic = true) {
  return {
    id: d.id, name: d.name, pointCount: d.pointCount, nodeCount: d.nodeCount, depth: d.depth, bytes: d.bytes,
    min: d.min, max: d.max, crs: { ...d.crs, name: crsShortName(d.crs) }, frame: d.frame, footprint: d.footprint, version: versionOf(d),
    owner: owner?.id ?? null, ownerName: owner?.name ?? null, public: isPublic, points: d.pointCount, areaM2: areaM2(d),
    thumbnail: thumbnailUrl(d), createdAt: d.createdAt,
  };
}

/** A layer as `GET /api/datasets/:id` lists it. */
export function layerSummary(l: LayerMeta) {
  return {
    name: l.name, version: l.version,
    attributes: l.attributes.map((a) => ({ name: a.name, type: a.type, min: a.min, max: a.max, noData: a.noData, ...(a.description ? { description: a.description } : {}) })),
    pointCount: l.pointCount, nodeCount: l.nodeCount, bytes: l.bytes, selection: l.selection, createdAt: l.createdAt,
    ...(l.runId ? { runId: l.runId } : {}), ...(l.provenance ? { provenance: l.provenance } : {}),
    url: `/api/datasets/${l.datasetId}/v/${l.version}/layers/${l.name}/nodes/{key}`,
    ...(l.products?.some((p) => p.name === 'regions') ? { regions: `/api/datasets/${l.datasetId}/v/${l.version}/layers/${l.name}/regions` } : {}),
  };
}

export function datasetDetail(d: DatasetMeta, layers: LayerMeta[] = []) {
  const version = versionOf(d);
  const side = 2 ** d.cubeBits;
  return {
    id: d.id, name: d.name, version, pointCount: d.pointCount, nodeCount: d.nodeCount, depth: d.depth,
    min: d.min, max: d.max, scale: d.scale, offset: d.offset,
    cube: { min: [0, 1, 2].map((a) => d.cubeMin[a] * d.scale[a] + d.offset[a]), size: [0, 1, 2].map((a) => side * d.scale[a]) },
    gridSize: d.gridSize,
    dimensions: d.dimensions.map((m) => ({
      name: m.name, type: m.type, min: m.min ?? null, max: m.max ?? null,
      ...(m.description ? { description: m.description } : {}), ...(m.extra ? { extra: true } : {}),
      ...(m.scale !== undefined ? { scale: m.scale } : {}), ...(m.offset !== undefined ? { offset: m.offset } : {}),
      ...(m.noData !== undefined ? { noData: m.noData } : {}),
    })),
    crs: d.crs, frame: d.frame, footprint: d.footprint, codec: d.codec,
    layers: layers.map(layerSummary),
    urls: {
      hierarchy: `/api/datasets/${d.id}/hierarchy`,
      node: `/api/datasets/${d.id}/v/${version}/nodes/{key}`,
    },
  };
}
