/**
 * Context layers of a workspace: the render configuration's `contextLayers` (schema: what is accepted, what
 * is refused and with which message), and GeoJSON / KML files uploaded to a workspace on the real server:
 * upload, list, read, delete, the rights of each principal, bad files named by their first problem, XXE
 * refused, the size limit, and reading through a share link.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ContextFiles, HttpError, RenderConfig } from '@vantage/access';
import { Store } from '@vantage/store';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { accessDbFor, closeDbFixture } from './db-fixture.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-context-'));
const storeDir = path.join(tmp, 'store');
let vs: VantageServer, srv: RunningServer;
const users: Record<string, { id: string; token: string }> = {};
let W = '', viewLink = '';

interface Res { status: number; headers: http.IncomingHttpHeaders; buf: Buffer; body: any }

function request(method: string, p: string, opts: { json?: unknown; raw?: string | Buffer; type?: string; headers?: Record<string, string> } = {}): Promise<Res> {
  const headers: Record<string, string> = { ...opts.headers };
  let payload: Buffer | undefined;
  if (opts.json !== undefined) { payload = Buffer.from(JSON.stringify(opts.json)); headers['content-type'] = 'application/json'; }
  if (opts.raw !== undefined) { payload = Buffer.from(opts.raw); if (opts.type) headers['content-type'] = opts.type; }
  if (payload) headers['content-length'] = String(payload.length);
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port: srv.port, path: p, method, headers, agent: false }, (res) => {
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const buf = Buffer.concat(chunks);
        let body: any = null;
        try { body = JSON.parse(buf.toString('utf8')); } catch { /* not JSON */ }
        resolve({ status: res.statusCode!, headers: res.headers, buf, body });
      });
    });
    req.on('error', reject);
    req.end(payload);
  });
}
type Who = 'owner' | 'editor' | 'viewer' | 'stranger' | 'anonymous' | 'viewLink';
const auth = (who: Who): Record<string, string> => (who === 'anonymous' ? {} : who === 'viewLink' ? { 'x-vantage-share': viewLink } : { authorization: `Bearer ${users[who].token}` });
const as = (who: Who, method: string, p: string, opts: { json?: unknown; raw?: string | Buffer; type?: string } = {}) => request(method, p, { ...opts, headers: auth(who) });

const GEO = 'application/geo+json', KML = 'application/vnd.google-earth.kml+xml';
const point = (lon: number, lat: number) => ({ type: 'Feature', properties: { name: `p ${lon}` }, geometry: { type: 'Point', coordinates: [lon, lat] } });
const collection = (features: unknown[]) => JSON.stringify({ type: 'FeatureCollection', features });
const upload = (who: Who, name: string, body: string | Buffer, type = GEO, ws = W) => as(who, 'POST', `/api/workspaces/${ws}/context-files?name=${encodeURIComponent(name)}`, { raw: body, type });
const version = async () => Number((await vs.access.db.get<{ version: number }>('SELECT version FROM workspaces WHERE id = ?', [W]))!.version);
const patchLayers = async (who: Who, contextLayers: unknown[]) => as(who, 'PATCH', `/api/workspaces/${W}`, { json: { version: await version(), renderConfig: { contextLayers } } });
const fileCount = async () => Number((await vs.access.db.get<{ n: number }>('SELECT count(*) AS n FROM context_files'))!.n);

const KML_OK = `<?xml version="1.0" encoding="UTF-8"?>
<kml xmlns="http://www.opengis.net/kml/2.2">
  <Document><name>Trails &amp; paths</name>
    <Placemark><name>A</name><Point><coordinates>-123.07,44.05,0</coordinates></Point></Placemark>
    <Placemark><name><![CDATA[B <b>bold</b>]]></name><LineString><coordinates>-123.07,44.05 -123.06,44.06</coordinates></LineString></Placemark>
  </Document>
</kml>
`;

beforeAll(async () => {
  Store.open(storeDir, { create: true }).close();
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), accessDb: await accessDbFor('context_layers') });
  srv = await vs.listen(0, '127.0.0.1');
  for (const name of ['owner', 'editor', 'viewer', 'stranger']) {
    const u = await vs.access.users.create({ username: name, password: `${name} password 42`, role: 'user' });
    users[name] = { id: u.id, token: (await vs.access.users.createToken(u.id, 'context')).token };
  }
  W = (await as('owner', 'POST', '/api/workspaces', { json: { name: 'Context' } })).body.id;
  expect((await as('owner', 'PUT', `/api/workspaces/${W}/members/${users.viewer.id}`, { json: { level: 'view' } })).status).toBe(200);
  expect((await as('owner', 'PUT', `/api/workspaces/${W}/members/${users.editor.id}`, { json: { level: 'edit' } })).status).toBe(200);
  viewLink = (await as('owner', 'POST', `/api/workspaces/${W}/links`, { json: { scope: 'view' } })).body.token;
}, 60_000);

afterAll(async () => {
  await srv?.close();
  await closeDbFixture();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('renderConfig.contextLayers', () => {
  const issues = (contextLayers: unknown) => {
    const r = RenderConfig.safeParse({ contextLayers });
    return r.success ? [] : r.error.issues.map((i) => `${i.path.join('.')}: ${i.message}`);
  };

  it('accepts each kind with its fields', () => {
    const layers = [
      { id: 'wms1', name: 'Cadastre', kind: 'wms', url: 'https://maps.example.org/wms', layers: 'parcels,buildings', format: 'image/png', opacity: 0.5 },
      { id: 'wmts1', name: 'Orthophoto', kind: 'wmts', url: 'https://maps.example.org/wmts/{TileMatrix}/{TileRow}/{TileCol}.jpg', layer: 'ortho', style: 'default', tileMatrixSetID: 'EPSG:3857', format: 'image/jpeg' },
      { id: 'x1', name: 'OSM', kind: 'xyz', url: 'https://{s}.tile.example.org/{z}/{x}/{y}.png', visible: false },
      { id: 'x2', name: 'TMS', kind: 'xyz', url: 'http://tms.example.org/{z}/{x}/{reverseY}.png' },
      { id: 'g1', name: 'Parcels', kind: 'geojson', url: '/api/workspaces/wabcd/context-files/fabcd', file: 'fabcd' },
      { id: 'k1', name: 'Trails', kind: 'kml', url: 'https://example.org/trails.kml' },
      { id: 't1', name: 'City', kind: '3dtiles', url: 'https://example.org/city/tileset.json' },
      { id: 'dtm', name: 'DTM', kind: 'xyz', url: '/api/datasets/demo/v/abc/rasters/dtm/tiles/{z}/{x}/{y}.png' },
    ];
    expect(issues(layers)).toEqual([]);
  });

  it('refuses what would not draw, naming the field', () => {
    expect(issues([{ id: 'a', name: 'x', kind: 'xyz', url: 'https://t.example.org/{z}/{x}.png' }]))
      .toEqual(['contextLayers.0.url: an XYZ URL needs {z}, {x} and {y} (or {reverseY}), e.g. https://tiles.example.org/{z}/{x}/{y}.png']);
    expect(issues([{ id: 'a', name: 'x', kind: 'wms', url: 'https://w.example.org/wms' }]))
      .toEqual(["contextLayers.0.layers: a WMS layer needs `layers`: the names of the server's layers, comma-separated"]);
    expect(issues([{ id: 'a', name: 'x', kind: 'wmts', url: 'https://w.example.org/wmts' }]))
      .toEqual(['contextLayers.0.layer: a WMTS layer needs `layer`', 'contextLayers.0.tileMatrixSetID: a WMTS layer needs `tileMatrixSetID`']);
    expect(issues([{ id: 'a', name: 'x', kind: 'geojson', url: 'javascript:alert(1)' }])).toEqual(['contextLayers.0.url: javascript: URLs are not allowed: http(s) only']);
    expect(issues([{ id: 'a', name: 'x', kind: 'geojson', url: '//evil.example.org/a.json' }])).toEqual(['contextLayers.0.url: a path of this server starts with /api/']);
    expect(issues([{ id: 'a', name: 'x', kind: 'geojson', url: '/etc/passwd' }])).toEqual(['contextLayers.0.url: a path of this server starts with /api/']);
    expect(issues([{ id: 'a', name: 'x', kind: 'geojson', url: 'https://u:p@example.org/a.json' }])).toEqual(['contextLayers.0.url: no user name or password in the URL']);
    expect(issues([{ id: 'a', name: 'x', kind: 'geojson', url: 'a.json' }])).toEqual(['contextLayers.0.url: not a URL: give an absolute http(s):// URL or a path starting with /api/']);
    expect(issues([{ id: 'a', name: 'x', kind: 'xyz', url: 'https://t.example.org/{z}/{x}/{y}.png', layers: 'a' }])).toEqual(['contextLayers.0.layers: `layers` belongs to wms layers, not xyz']);
    expect(issues([{ id: 'a', name: 'x', kind: 'shapefile', url: 'https://e.org/a.shp' }])[0]).toMatch(/^contextLayers\.0\.kind: /);
    expect(issues([{ id: 'a', name: 'x'.repeat(201), kind: 'kml', url: 'https://e.org/a.kml' }])[0]).toMatch(/^contextLayers\.0\.name: .*200/);
    expect(issues([{ id: 'a', name: 'x', kind: 'kml', url: 'https://e.org/a.kml', opacity: 2 }])[0]).toMatch(/^contextLayers\.0\.opacity: /);
    expect(issues([{ id: 'a', name: 'x', kind: 'kml', url: 'https://e.org/a.kml', colour: 'red' }])[0]).toMatch(/^contextLayers\.0: .*colour/);
    const twice = { id: 'a', name: 'x', kind: 'kml', url: 'https://e.org/a.kml' };
    expect(issues([twice, twice])).toEqual(['contextLayers.1.id: layer id a is used twice']);
    const many = Array.from({ length: 51 }, (_, i) => ({ id: `l${i}`, name: `L ${i}`, kind: 'kml', url: 'https://e.org/a.kml' }));
    expect(issues(many)).toEqual(['contextLayers: at most 50 context layers']);
  });

  it('is stored by the workspace PATCH (editors), refused with the field named', async () => {
    const layer = { id: 'osm', name: 'OSM', kind: 'xyz', url: 'https://tile.example.org/{z}/{x}/{y}.png', opacity: 0.7 };
    const ok = await patchLayers('editor', [layer]);
    expect(ok.status).toBe(200);
    expect((await as('viewer', 'GET', `/api/workspaces/${W}`)).body.renderConfig.contextLayers).toEqual([layer]);
    expect((await patchLayers('viewer', [layer])).status).toBe(403);
    const bad = await patchLayers('editor', [{ ...layer, url: 'https://tile.example.org/{z}/{x}.png' }]);
    expect(bad.status).toBe(400);
    expect(bad.body.error.message).toBe('body.renderConfig.contextLayers.0.url: an XYZ URL needs {z}, {x} and {y} (or {reverseY}), e.g. https://tiles.example.org/{z}/{x}/{y}.png');
    const ghost = await patchLayers('editor', [{ id: 'g', name: 'G', kind: 'geojson', url: `/api/workspaces/${W}/context-files/fnothere1`, file: 'fnothere1' }]);
    expect(ghost.status).toBe(400);
    expect(ghost.body.error.message).toBe(`body.renderConfig.contextLayers.0.file: no uploaded file fnothere1 in workspace ${W}`);
  });
});

describe('context files', () => {
  it('uploads, lists, serves and deletes a GeoJSON file; deleting drops its layers', async () => {
    const text = collection([point(-123.07, 44.05), point(-123.06, 44.06)]);
    const r = await upload('editor', 'Two points', text);
    expect(r.status).toBe(201);
    expect(r.body).toMatchObject({ name: 'Two points', kind: 'geojson', bytes: Buffer.byteLength(text), features: 2, url: `/api/workspaces/${W}/context-files/${r.body.id}` });
    expect(Date.parse(r.body.createdAt)).toBeGreaterThan(Date.now() - 60_000);
    const list = await as('viewer', 'GET', `/api/workspaces/${W}/context-files`);
    expect(list.status).toBe(200);
    expect(list.body.files.map((f: { id: string }) => f.id)).toContain(r.body.id);
    const got = await as('viewer', 'GET', r.body.url);
    expect(got.status).toBe(200);
    expect(got.headers['content-type']).toBe('application/geo+json');
    expect(got.headers['x-content-type-options']).toBe('nosniff');
    expect(got.buf.toString('utf8')).toBe(text);
    expect((await request('GET', r.body.url, { headers: { ...auth('viewer'), 'if-none-match': String(got.headers.etag) } })).status).toBe(304);

    const layer = { id: 'pts', name: 'Two points', kind: 'geojson', url: r.body.url, file: r.body.id };
    const other = { id: 'osm', name: 'OSM', kind: 'xyz', url: 'https://tile.example.org/{z}/{x}/{y}.png' };
    expect((await patchLayers('editor', [layer, other])).status).toBe(200);
    expect((await as('viewer', 'DELETE', r.body.url)).status).toBe(403);
    const v = await version();
    const del = await as('editor', 'DELETE', r.body.url);
    expect(del.status).toBe(200);
    expect(del.body).toEqual({ ok: true, layersRemoved: 1 });
    const after = (await as('owner', 'GET', `/api/workspaces/${W}`)).body;
    expect(after.renderConfig.contextLayers).toEqual([other]);
    expect(after.version).toBe(v + 1);
    expect((await as('owner', 'GET', r.body.url)).status).toBe(404);
    expect((await as('owner', 'DELETE', r.body.url)).status).toBe(404);
  });

  it('uploads KML (as any of its media types) and serves it as KML', async () => {
    const r = await upload('owner', 'Trails', KML_OK, 'application/xml');
    expect(r.status).toBe(201);
    expect(r.body).toMatchObject({ kind: 'kml', features: 2 });
    const got = await as('viewLink', 'GET', r.body.url);
    expect(got.status).toBe(200);
    expect(got.headers['content-type']).toBe(`${KML}; charset=utf-8`);
    expect(got.headers['content-security-policy']).toMatch(/sandbox/);
    expect(got.buf.toString('utf8')).toBe(KML_OK);
    expect((await upload('owner', 'Trails 2', KML_OK, KML)).status).toBe(201);
    // A GeoJSON sent as application/json is read as the file, not by the API's JSON parser.
    expect((await upload('owner', 'as json', collection([point(1, 2)]), 'application/json')).body).toMatchObject({ kind: 'geojson', features: 1 });
  });

  it('gives each principal its rights: editors upload and delete, viewers and view links read, strangers see nothing', async () => {
    const body = collection([point(10, 50)]);
    expect((await upload('editor', 'e', body)).status).toBe(201);
    expect((await upload('owner', 'o', body)).status).toBe(201);
    const before = await fileCount();
    for (const [who, status] of [['viewer', 403], ['viewLink', 403], ['stranger', 404], ['anonymous', 404]] as const) {
      const r = await upload(who, 'refused', body);
      expect(r.status, who).toBe(status);
    }
    expect(await fileCount()).toBe(before);
    const f = (await upload('owner', 'shared', body)).body;
    for (const [who, status] of [['owner', 200], ['editor', 200], ['viewer', 200], ['viewLink', 200], ['stranger', 404], ['anonymous', 404]] as const) {
      expect((await as(who, 'GET', f.url)).status, who).toBe(status);
      expect((await as(who, 'GET', `/api/workspaces/${W}/context-files`)).status, who).toBe(status);
    }
    for (const [who, status] of [['stranger', 404], ['anonymous', 404], ['viewLink', 403], ['viewer', 403]] as const) {
      expect((await as(who, 'DELETE', f.url)).status, who).toBe(status);
    }
    // A file of another workspace is not reachable through this one.
    const W2 = (await as('stranger', 'POST', '/api/workspaces', { json: { name: 'theirs' } })).body.id;
    const theirs = (await upload('stranger', 'theirs', body, GEO, W2)).body;
    expect((await as('owner', 'GET', `/api/workspaces/${W}/context-files/${theirs.id}`)).status).toBe(404);
    expect((await as('owner', 'GET', `/api/workspaces/${W2}/context-files/${theirs.id}`)).status).toBe(404);
    // Deleting the workspace deletes its files.
    expect((await as('stranger', 'DELETE', `/api/workspaces/${W2}`)).status).toBe(200);
    expect(Number((await vs.access.db.get<{ n: number }>('SELECT count(*) AS n FROM context_files WHERE workspace_id = ?', [W2]))!.n)).toBe(0);
  });

  it('refuses a bad GeoJSON file with its first problem and where it is; nothing is stored', async () => {
    const before = await fileCount();
    const cases: [string, string][] = [
      [collection([point(1, 2), point(3, 4), point(5, 6), { type: 'Feature', properties: {}, geometry: { type: 'LineString', coordinates: [['a', 2], [3, 4]] } }]),
        'features[3].geometry.coordinates[0][0]: "a" is not a finite number'],
      [collection([point(1, 2), { type: 'Feature', properties: {}, geometry: { type: 'LineString', coordinates: [[1, 2]] } }]),
        'features[1].geometry.coordinates: a LineString needs at least 2 positions, not 1'],
      [collection([{ type: 'Feature', geometry: { type: 'Polygon', coordinates: [[[0, 0], [1, 0], [1, 1], [0, 1]]] } }]),
        'features[0].geometry.coordinates[0]: a linear ring ends where it starts (first and last positions equal)'],
      [collection([{ type: 'Feature', geometry: { type: 'Circle', coordinates: [0, 0] } }]),
        'features[0].geometry.type: "Circle" is not a geometry type (Point, MultiPoint, LineString, MultiLineString, Polygon, MultiPolygon, GeometryCollection)'],
      [collection([{ type: 'Feature', properties: {} }]), 'features[0].geometry: a feature needs "geometry" (null when it has none)'],
      [collection([point(637100, 849100)]), 'features[0].geometry.coordinates[0]: longitude 637100 is outside -180…180: GeoJSON coordinates are WGS 84 longitude, latitude (reproject the file)'],
      ['{"type":"FeatureCollection","features":[{"type":"Feature","geometry":{"type":"Point","coordinates":[1e999,0]}}]}', 'features[0].geometry.coordinates[0]: null is not a finite number'],
      [JSON.stringify({ type: 'FeatureCollection', crs: { type: 'name', properties: { name: 'urn:ogc:def:crs:EPSG::2992' } }, features: [] }),
        'crs: the file names the CRS "urn:ogc:def:crs:EPSG::2992": only WGS 84 longitude/latitude (RFC 7946) can be drawn; reproject it to EPSG:4326'],
      ['{"type":"Topology"}', 'type: "Topology" is not a GeoJSON type (FeatureCollection, Feature or a geometry)'],
      ['{"type": "FeatureCollection", "features": [', 'not valid JSON: '],
      ['', 'the file is empty'],
    ];
    for (const [body, message] of cases) {
      const r = await upload('editor', 'bad.geojson', body);
      expect(r.status, message).toBe(400);
      expect(r.body.error.code).toBe('bad_request');
      expect(r.body.error.message.startsWith(`bad.geojson: not a valid GeoJSON file: ${message}`), `${r.body.error.message} ≠ ${message}`).toBe(true);
    }
    const utf16 = Buffer.from(`\ufeff${collection([])}`, 'utf16le');
    expect((await upload('editor', 'u16', utf16)).body.error.message).toBe('u16: not a valid GeoJSON file: the file is UTF-16: GeoJSON is UTF-8');
    expect(await fileCount()).toBe(before);
  });

  it('refuses bad KML, and any DOCTYPE (XXE, entity expansion), with line and column', async () => {
    const before = await fileCount();
    const xxe = `<?xml version="1.0"?>\n<!DOCTYPE kml [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>\n<kml><Document><name>&xxe;</name></Document></kml>`;
    const bomb = `<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;&lol;">]>\n<kml>&lol2;</kml>`;
    const cases: [string, string][] = [
      [xxe, 'line 2, column 1: DOCTYPE and ENTITY declarations are refused (they can read files or expand without bound; KML needs none)'],
      [bomb, 'line 2, column 1: DOCTYPE and ENTITY declarations are refused'],
      ['<kml><Document><name>&xxe;</name></Document></kml>', 'line 1, column 22: the entity &xxe; is not defined'],
      ['<kml>\n  <Document>\n    <Placemark></Document>\n</kml>', 'line 3, column 16: the end tag </Document> does not match <Placemark> (opened at line 3, column 5)'],
      ['<kml><Document>', 'line 1, column 6: <Document> is never closed'],
      ['<?xml version="1.0"?>\n<gpx version="1.1"></gpx>', 'line 2, column 1: the root element is <gpx>, not <kml>: this is not a KML file'],
      ['<kml a="1" a="2"></kml>', 'line 1, column 12: the attribute a appears twice in <kml>'],
      ['<kml><name>a < b</name></kml>', 'line 1, column 14: a "<" that starts no tag'],
      ['<kml></kml><kml></kml>', 'line 1, column 12: a second root element <kml>'],
      ['<?xml version="1.0" encoding="ISO-8859-1"?><kml></kml>', 'line 1, column 1: the file declares the encoding ISO-8859-1: upload KML as UTF-8'],
      ['PK\u0003\u0004 zipped', 'this is a ZIP archive (KMZ?): upload the .kml inside it'],
      ['just text', 'line 1, column 1: text outside the root element'],
    ];
    for (const [body, message] of cases) {
      const r = await upload('editor', 'bad', body, KML);
      expect(r.status, message).toBe(400);
      expect(r.body.error.message.startsWith(`bad: not a valid KML file: ${message}`), `${r.body.error.message} ≠ ${message}`).toBe(true);
    }
    expect(await fileCount()).toBe(before);
  });

  it('refuses files past the size limit (413) and other media types (415)', async () => {
    const before = await fileCount();
    // 21 MiB of valid GeoJSON: refused for its size alone.
    const big = Buffer.alloc(21 * 1024 * 1024, 0x20);
    Buffer.from(collection([])).copy(big);
    const r = await upload('editor', 'big', big);
    expect(r.status).toBe(413);
    expect(r.body.error).toEqual({ code: 'payload_too_large', message: `the file is larger than ${20 * 1024 * 1024} bytes (20 MiB), the most this accepts` });
    const t = await upload('editor', 'text', collection([]), 'text/plain');
    expect(t.status).toBe(415);
    expect(t.body.error.message).toBe('send the file as application/geo+json, application/json, application/vnd.google-earth.kml+xml, application/xml, text/xml, not text/plain');
    const noName = await as('editor', 'POST', `/api/workspaces/${W}/context-files`, { raw: collection([]), type: GEO });
    expect(noName.status).toBe(400);
    expect(noName.body.error.message).toMatch(/^query\.name: /);
    expect(await fileCount()).toBe(before);
    // The server still answers normally after the refused upload.
    expect((await upload('editor', 'after', collection([point(0, 0)]))).status).toBe(201);
  });

  it('keeps a workspace within its total: the file past it is refused (413) and nothing is stored', async () => {
    const owner = { user: { id: users.owner.id, username: 'owner', displayName: 'owner', role: 'user' as const }, link: null, via: 'token' as const };
    const small = new ContextFiles(vs.access.db, vs.access.workspaces, { fileBytes: 10_000, workspaceBytes: 600 });
    const ws = (await vs.access.workspaces.create(owner, { name: 'small', description: '', datasets: [], renderConfig: {} }, () => true)).id;
    const data = Buffer.from(collection([point(1, 1), point(2, 2), point(3, 3), point(4, 4)]));
    expect(data.length).toBeGreaterThan(300);
    expect((await small.add(owner, ws, { name: 'first', kind: 'geojson', data })).features).toBe(4);
    let err: unknown;
    try { await small.add(owner, ws, { name: 'second', kind: 'geojson', data }); } catch (e) { err = e; }
    expect(err).toBeInstanceOf(HttpError);
    expect((err as HttpError).status).toBe(413);
    expect((err as HttpError).message).toBe(`the workspace's context files would take ${2 * data.length} bytes, more than the 600 allowed: delete some first`);
    expect((await small.list(owner, ws)).map((f) => f.name)).toEqual(['first']);
  });

  it('documents the routes in the OpenAPI document', async () => {
    const doc = (await request('GET', '/api/openapi.json')).body;
    const post = doc.paths['/api/workspaces/{id}/context-files'].post;
    expect(Object.keys(post.requestBody.content)).toEqual(['application/geo+json', 'application/json', 'application/vnd.google-earth.kml+xml', 'application/xml', 'text/xml']);
    expect(doc.paths['/api/workspaces/{id}/context-files/{file}'].get).toBeTruthy();
    expect(doc.paths['/api/workspaces/{id}/context-files/{file}'].delete).toBeTruthy();
  });
});
