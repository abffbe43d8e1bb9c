/**
 * A context layer as the workspace's render configuration stores it (`renderConfig.contextLayers`; the
 * server's zod schema, packages/access/src/schemas.ts, is the rule: this mirrors it for the client).
 */
import type * as Cesium from 'cesium';

/**
 * What the layers use of the viewer: a Cesium Viewer, or the CesiumWidget the globe is (@cesium/engine: the
 * same scene, imageryLayers, dataSources, dataSourceDisplay).
 */
export type GlobeViewer = Pick<Cesium.Viewer, 'scene' | 'imageryLayers' | 'dataSources' | 'dataSourceDisplay' | 'isDestroyed'>;

export type ContextLayerKind = 'wms' | 'wmts' | 'xyz' | 'geojson' | 'kml' | '3dtiles';

export interface ContextLayer {
  id: string;
  name: string;
  kind: ContextLayerKind;
  url: string;
  visible?: boolean;
  opacity?: number;
  /** WMS: the server's layer names, comma-separated. */
  layers?: string;
  /** WMTS: layer, style, tile matrix set and image type. */
  layer?: string;
  style?: string;
  tileMatrixSetID?: string;
  format?: string;
  /** The id of an uploaded file of the workspace. */
  file?: string;
}

export interface LayerStatus {
  id: string;
  ok: boolean;
  error?: string;
  /** Still loading (GeoJSON / KML / tileset not there yet). */
  loading?: boolean;
}

export const KIND_LABELS: Record<ContextLayerKind, string> = {
  wms: 'WMS', wmts: 'WMTS', xyz: 'XYZ tiles', geojson: 'GeoJSON', kml: 'KML', '3dtiles': '3D Tiles',
};

export interface WorkspaceLike { id: string; version: number; renderConfig: Record<string, unknown> }

/** The layers of a render configuration (none when it holds no list). */
export function layersOf(ws: WorkspaceLike | null): ContextLayer[] {
  const l = ws?.renderConfig.contextLayers;
  return Array.isArray(l) ? l as ContextLayer[] : [];
}
