/**
 * Structural check of an uploaded GeoJSON file (RFC 7946) before it is stored as a context layer: the globe
 * draws it with Cesium's GeoJsonDataSource, which fails late and vaguely on a bad file (or draws nothing), so
 * the upload names the first problem with its path instead (`features[3].geometry.coordinates[0]: …`).
 */
import { isUtf8 } from 'node:buffer';

/** A UTF-16 byte order mark, either order. */
export const utf16 = (b: Buffer): boolean => b.length >= 2 && ((b[0] === 0xff && b[1] === 0xfe) || (b[0] === 0xfe && b[1] === 0xff));

export class ContextFileError extends Error {
  constructor(message: string) {
    super(message);
    this.name = 'ContextFileError';
  }
}

type J = unknown;
const isObj = (v: J): v is Record<string, J> => typeof v === 'object' && v !== null && !Array.isArray(v);
const GEOMETRY_TYPES = ['Point', 'MultiPoint', 'LineString', 'MultiLineString', 'Polygon', 'MultiPolygon', 'GeometryCollection'];
/** GeometryCollections inside GeometryCollections: RFC 7946 §3.1.8 advises against nesting at all. */
const MAX_NESTING = 8;
/** CRS names Cesium's GeoJsonDataSource reads (it refuses any other with "Unknown crs name"). */
const WGS84_NAMES = /^(EPSG:4326|urn:ogc:def:crs:OGC:1\.3:CRS84|urn:ogc:def:crs:EPSG::4326)$/i;

function fail(path: string, message: string): never {
  throw new ContextFileError(`${path ? `${path}: ` : ''}${message}`);
}

function position(v: J, path: string): void {
  if (!Array.isArray(v)) fail(path, 'a position is an array of numbers [longitude, latitude(, height)]');
  if (v.length < 2 || v.length > 3) fail(path, `a position has 2 or 3 numbers, not ${v.length}`);
  v.forEach((n, i) => {
    if (typeof n !== 'number' || !Number.isFinite(n)) fail(`${path}[${i}]`, `${JSON.stringify(n) ?? String(n)} is not a finite number`);
  });
  const [lon, lat] = v as number[];
  // GeoJSON is WGS 84 longitude/latitude; projected coordinates (metres) would land nowhere on the globe.
  if (lon < -180 || lon > 180) fail(`${path}[0]`, `longitude ${lon} is outside -180…180: GeoJSON coordinates are WGS 84 longitude, latitude (reproject the file)`);
  if (lat < -90 || lat > 90) fail(`${path}[1]`, `latitude ${lat} is outside -90…90: GeoJSON coordinates are WGS 84 longitude, latitude (reproject the file)`);
}

function positions(v: J, path: string, min: number, what: string): void {
  if (!Array.isArray(v)) fail(path, `expected an array of positions (${what})`);
  if (v.length < min) fail(path, `${what} needs at least ${min} positions, not ${v.length}`);
  v.forEach((p, i) => position(p, `${path}[${i}]`));
}

function rings(v: J, path: string): void {
  if (!Array.isArray(v)) fail(path, 'a polygon is an array of linear rings');
  v.forEach((r, i) => {
    positions(r, `${path}[${i}]`, 4, 'a linear ring');
    const ring = r as number[][], a = ring[0], b = ring[ring.length - 1];
    if (a.length !== b.length || a.some((x, k) => x !== b[k])) fail(`${path}[${i}]`, 'a linear ring ends where it starts (first and last positions equal)');
  });
}

function list(v: J, path: string, each: (x: J, p: string) => void, what: string): void {
  if (!Array.isArray(v)) fail(path, `expected an array of ${what}`);
  v.forEach((x, i) => each(x, `${path}[${i}]`));
}

function geometry(g: J, path: string, depth = 0): void {
  if (!isObj(g)) fail(path, 'a geometry is an object with "type" and "coordinates"');
  const t = g.type;
  if (typeof t !== 'string' || !GEOMETRY_TYPES.includes(t)) fail(`${path}${path ? '.' : ''}type`, `${JSON.stringify(t) ?? 'nothing'} is not a geometry type (${GEOMETRY_TYPES.join(', ')})`);
  const at = (k: string) => `${path}${path ? '.' : ''}${k}`;
  if (t === 'GeometryCollection') {
    if (depth >= MAX_NESTING) fail(path, `GeometryCollections nested more than ${MAX_NESTING} deep`);
    list(g.geometries, at('geometries'), (x, p) => geometry(x, p, depth + 1), 'geometries');
    return;
  }
  const c = g.coordinates, p = at('coordinates');
  if (c === undefined) fail(p, `a ${t} needs "coordinates"`);
  if (t === 'Point') position(c, p);
  else if (t === 'MultiPoint') positions(c, p, 0, 'a MultiPoint');
  else if (t === 'LineString') positions(c, p, 2, 'a LineString');
  else if (t === 'MultiLineString') list(c, p, (x, q) => positions(x, q, 2, 'a LineString'), 'LineStrings');
  else if (t === 'Polygon') rings(c, p);
  else list(c, p, (x, q) => rings(x, q), 'polygons');
}

function feature(f: J, path: string): void {
  const at = (k: string) => `${path}${path ? '.' : ''}${k}`;
  if (!isObj(f)) fail(path, 'a feature is an object with "type": "Feature"');
  if (f.type !== 'Feature') fail(at('type'), `expected "Feature", not ${JSON.stringify(f.type) ?? 'nothing'}`);
  if (!('geometry' in f)) fail(at('geometry'), 'a feature needs "geometry" (null when it has none)');
  if (f.geometry !== null) geometry(f.geometry, at('geometry'));
  if (f.properties !== undefined && f.properties !== null && !isObj(f.properties)) fail(at('properties'), 'properties are an object or null');
}

/** Checks a parsed GeoJSON document; answers how many features it holds (a bare geometry is one). */
export function checkGeoJson(doc: J): number {
  if (!isObj(doc)) fail('', 'a GeoJSON file is an object (FeatureCollection, Feature or a geometry)');
  const crs = doc.crs;
  if (crs !== undefined && crs !== null) {
    const name = isObj(crs) && isObj(crs.properties) ? crs.properties.name : undefined;
    if (typeof name !== 'string' || !WGS84_NAMES.test(name.trim())) {
      fail('crs', `the file names the CRS ${JSON.stringify(name ?? crs)}: only WGS 84 longitude/latitude (RFC 7946) can be drawn; reproject it to EPSG:4326`);
    }
  }
  if (doc.type === 'FeatureCollection') {
    list(doc.features, 'features', feature, 'features');
    return (doc.features as J[]).length;
  }
  if (doc.type === 'Feature') {
    feature(doc, '');
    return 1;
  }
  if (typeof doc.type === 'string' && GEOMETRY_TYPES.includes(doc.type)) {
    geometry(doc, '');
    return 1;
  }
  return fail('type', `${JSON.stringify(doc.type) ?? 'nothing'} is not a GeoJSON type (FeatureCollection, Feature or a geometry)`);
}

/** Decodes and checks the bytes of an upload: UTF-8 JSON (a UTF-8 byte order mark is tolerated). */
export function parseGeoJson(buf: Buffer): { features: number } {
  if (!Buffer.isBuffer(buf) || buf.length === 0) fail('', 'the file is empty');
  if (!isUtf8(buf)) fail('', utf16(buf) ? 'the file is UTF-16: GeoJSON is UTF-8' : 'the file is not valid UTF-8 (GeoJSON is UTF-8)');
  let text = buf.toString('utf8');
  if (text.charCodeAt(0) === 0xfeff) text = text.slice(1);
  let doc: J;
  try {
    doc = JSON.parse(text);
  } catch (e) {
    // V8's message names the position ("Unexpected token } in JSON at position 12"): no internals.
    return fail('', `not valid JSON: ${(e as Error).message.slice(0, 200)}`);
  }
  return { features: checkGeoJson(doc) };
}
