/**
 * A workspace's annotations and measurements as a GeoJSON FeatureCollection: coordinates as stored, x, y, z
 * (the workspace frame: its render configuration's `crs`, else its first dataset's CRS, which the viewer
 * places the others into; point, volume and profile measurements are in the CRS of the dataset they name,
 * the same one unless the workspace mixes CRSs). The CRS is
 * named in the 2008 GeoJSON `crs` member (RFC 7946 dropped it, but GIS software still reads it and the data
 * is rarely WGS 84): `urn:ogc:def:crs:EPSG::<code>`, or the WKT when the dataset has no EPSG code.
 */
import type { ElementRecord } from './schemas.ts';

type V3 = [number, number, number];
export interface CrsInfo { epsg?: number; wkt?: string }

interface Feature { type: 'Feature'; id: string; geometry: { type: string; coordinates: unknown }; properties: Record<string, unknown> }

const ring = (pts: V3[]): V3[] => [...pts, pts[0]];

/** A profile's result without its per-point arrays (up to 100 000 points each: the chart's, not a GIS's). */
function summary(result: unknown): unknown {
  if (!result || typeof result !== 'object') return result;
  const { station: _s, offset: _o, z: _z, segments, ...rest } = result as Record<string, unknown>;
  return segments ? { ...rest, segments } : rest;
}

function feature(e: ElementRecord): Feature | null {
  const d = e.data as Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any
  const base = { kind: e.kind, version: e.version, createdBy: e.createdBy, updatedBy: e.updatedBy, created: e.created, updated: e.updated };
  if (e.kind === 'annotation') {
    const t = d.target;
    const geometry = t.type === 'point' ? { type: 'Point', coordinates: t.position } : { type: 'Polygon', coordinates: [ring(t.polygon)] };
    return { type: 'Feature', id: e.id, geometry, properties: { ...base, type: t.type, title: d.title, text: d.text, ...(d.camera ? { camera: d.camera } : {}), ...(d.color ? { color: d.color } : {}) } };
  }
  if (e.kind !== 'measurement') return null;
  const geometry = d.type === 'point' ? { type: 'Point', coordinates: d.position }
    : d.type === 'distance' || d.type === 'height' || d.type === 'angle' ? { type: 'LineString', coordinates: d.points }
      : d.type === 'profile' ? { type: 'LineString', coordinates: d.line }
        : { type: 'Polygon', coordinates: [ring(d.polygon)] };
  const extra = d.type === 'point' ? { ...(d.dataset ? { dataset: d.dataset } : {}), ...(d.attributes ? { attributes: d.attributes } : {}) }
    : d.type === 'volume' ? { dataset: d.dataset, base: d.base, ...(d.cellSize ? { cellSize: d.cellSize } : {}) }
    : d.type === 'profile' ? { dataset: d.dataset, width: d.width } : {};
  return { type: 'Feature', id: e.id, geometry, properties: { ...base, type: d.type, ...(d.name ? { name: d.name } : {}), ...extra, result: summary(e.result) } };
}

export function elementsGeoJson(ws: { id: string; name: string }, elements: ElementRecord[], crs: CrsInfo | null, dataset: string | null): Record<string, unknown> {
  const named = crs?.epsg ? { type: 'name', properties: { name: `urn:ogc:def:crs:EPSG::${crs.epsg}` } }
    : crs?.wkt ? { type: 'name', properties: { name: crs.wkt } } : null;
  return {
    type: 'FeatureCollection',
    name: ws.name,
    ...(named ? { crs: named } : {}),
    // Foreign members: where the coordinates' frame comes from.
    workspace: ws.id,
    crsDataset: dataset,
    features: elements.map(feature).filter((f): f is Feature => f !== null),
  };
}
