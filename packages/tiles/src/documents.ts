/** The JSON documents of the tile API (see docs/api.md): what the routes answer, built from catalog rows. */
import type { DatasetMeta, LayerMeta, NodeRecord } from '@vantage/store';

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

export function datasetSummary(d: DatasetMeta) {
  return {
    id: d.id, name: d.name, pointCount: d.pointCount, nodeCount: d.nodeCount, depth: d.depth, bytes: d.bytes,
    min: d.min, max: d.max, crs: d.crs, frame: d.frame, footprint: d.footprint, version: versionOf(d),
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
