/**
 * Users, rights, workspaces and share links on the real server: the authorization matrix over every route
 * of the app (the route list comes from the express router, so a new route fails this test until it is
 * classified), CSRF and sessions, the login rate limit, concurrent editing by ten users with convergence,
 * change streams, bad input, measurements, and durability across a restart.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { ingest } from '@vantage/lod';
import { buildRasters } from '@vantage/rasters';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { REPO_ROOT, sharedData } from './data.ts';
import { accessDbFor, closeDbFixture, dbVariant } from './db-fixture.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-access-'));
const storeDir = path.join(tmp, 'store');
const plansDir = path.join(tmp, 'plans');
let vs: VantageServer, srv: RunningServer;
/** The access database of this run: PostgreSQL in the pg variant (tests/access.pg.test.ts), else <store>/access.sqlite. */
let accessDb: string | undefined;

interface Res { status: number; headers: http.IncomingHttpHeaders; text: string; body: any }

function request(method: string, p: string, opts: { json?: unknown; raw?: string | Buffer; headers?: Record<string, string>; port?: number } = {}): Promise<Res> {
  const headers: Record<string, string> = { ...opts.headers };
  let payload: Buffer | undefined;
  if (opts.json !== undefined) { payload = Buffer.from(JSON.stringify(opts.json)); headers['content-type'] ??= 'application/json'; }
  if (opts.raw !== undefined) payload = Buffer.from(opts.raw);
  if (payload) headers['content-length'] = String(payload.length);
  return new Promise((resolve, reject) => {
    const req = http.request({ host: '127.0.0.1', port: opts.port ?? srv.port, path: p, method, headers, agent: false }, (res) => {
      // Event streams never end: take what the first chunk says and hang up.
      if (String(res.headers['content-type']).startsWith('text/event-stream')) {
        res.once('data', (d: Buffer) => { resolve({ status: res.statusCode!, headers: res.headers, text: d.toString(), body: null }); req.destroy(); });
        return;
      }
      const chunks: Buffer[] = [];
      res.on('data', (c: Buffer) => chunks.push(c));
      res.on('end', () => {
        const text = Buffer.concat(chunks).toString('utf8');
        let body: any = null;
        try { body = JSON.parse(text); } catch { /* not JSON */ }
        resolve({ status: res.statusCode!, headers: res.headers, text, body });
      });
    });
    req.on('error', reject);
    req.end(payload);
  });
}

// ------------------------------------------------------------------ the cast
type Who = 'anonymous' | 'stranger' | 'viewer' | 'editor' | 'owner' | 'admin' | 'viewLink' | 'editLink' | 'expiredLink' | 'revokedLink';
const WHO: Who[] = ['anonymous', 'stranger', 'viewer', 'editor', 'owner', 'admin', 'viewLink', 'editLink', 'expiredLink', 'revokedLink'];
const users: Record<string, { id: string; token: string }> = {};
const links: Record<string, string> = {};
let W = '', DS = 'demo', PUB = 'pub';
let demoVersion = '';

function headersOf(who: Who): Record<string, string> {
  if (who in users) return { authorization: `Bearer ${users[who].token}` };
  if (who.endsWith('Link')) return { 'x-vantage-share': links[who] };
  return {};
}

/** DS's DTM and ortho, built once (the raster rows of the matrix): their listing entries by name. */
let dsRasters: Promise<Record<string, { geotiff: string; tiles: string; terrain: string }>> | null = null;
const rastersOfDs = () => (dsRasters ??= buildRasters({ store: vs.store, dataset: DS, products: ['dtm', 'ortho'] })
  .then(() => as('owner', 'GET', `/api/datasets/${DS}/rasters`))
  .then((r) => Object.fromEntries(r.body.rasters.map((x: { name: string }) => [x.name, x]))));
/** A small panorama of DS from the centre of its box (the panorama rows of the matrix). */
const panoramaQuery = () => {
  const m = vs.store.getDataset(DS)!;
  return `datasets=${DS}&position=${[0, 1, 2].map((i) => ((m.min[i] + m.max[i]) / 2).toFixed(3)).join(',')}&width=128&height=64`;
};
const as = (who: Who, method: string, p: string, opts: { json?: unknown; headers?: Record<string, string> } = {}) =>
  request(method, p, { ...opts, headers: { ...headersOf(who), ...opts.headers } });

beforeAll(async () => {
  await ingest(storeDir, [sharedData('pdal/autzen_trim.las')], { id: DS, maxLeafPoints: 20_000, workers: 2 });
  await ingest(storeDir, [sharedData('pdal/mvk-thin.las')], { id: PUB, workers: 1 });
  fs.mkdirSync(plansDir, { recursive: true });
  // A process that stores an outlier layer into a dataset: reading needs view, writing needs edit rights.
  fs.writeFileSync(path.join(plansDir, 'sor-layer.json'), JSON.stringify({
    name: 'SOR layer', description: 'flags statistical outliers of a stored dataset as a layer',
    nodes: [
      { id: 'read', type: 'readers.dataset', options: { store: '/nowhere', dataset: 'demo' } },
      { id: 'sor', type: 'filters.outliers', options: { action: 'flag' } },
      { id: 'write', type: 'writers.attributes', options: { store: '/nowhere', layer: 'sor' } },
    ],
    connections: [{ from: 'read', to: 'sor' }, { from: 'sor', to: 'write' }],
  }));
  // The matrix starts many jobs per user: above the default per-user job quota (tests/processes.test.ts tests it).
  accessDb = await accessDbFor('access_matrix');
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [plansDir], pipelineThreads: 2, maxJobsPerUser: 1000, accessDb });
  srv = await vs.listen(0, '127.0.0.1');
  const a = vs.access;
  for (const [name, role] of [['owner', 'user'], ['viewer', 'user'], ['editor', 'user'], ['stranger', 'user'], ['admin', 'admin']] as const) {
    const u = await a.users.create({ username: name, password: `${name} password 42`, role });
    users[name] = { id: u.id, token: (await a.users.createToken(u.id, 'matrix')).token };
  }
  await a.datasets.set(DS, { owner: users.owner.id, public: false });
  a.datasets.grant(DS, users.viewer.id, 'view', null);
  a.datasets.grant(DS, users.editor.id, 'edit', null);
  a.datasets.set(PUB, { public: true });
  demoVersion = vs.store.getDataset(DS)!.dir.split('@')[1];
  const r = await as('owner', 'POST', '/api/workspaces', { json: { name: 'Survey 2026', datasets: [DS] } });
  expect(r.status).toBe(201);
  W = r.body.id;
  expect((await as('owner', 'PUT', `/api/workspaces/${W}/members/${users.viewer.id}`, { json: { level: 'view' } })).status).toBe(200);
  expect((await as('owner', 'PUT', `/api/workspaces/${W}/members/${users.editor.id}`, { json: { level: 'edit' } })).status).toBe(200);
  for (const [name, scope] of [['viewLink', 'view'], ['editLink', 'edit'], ['expiredLink', 'view'], ['revokedLink', 'edit']] as const) {
    const l = await as('owner', 'POST', `/api/workspaces/${W}/links`, { json: { scope, expiresInDays: 30 } });
    expect(l.status).toBe(201);
    expect(l.body.token).toMatch(/^vl_[A-Za-z0-9_-]{43}$/); // 256 random bits
    links[name] = l.body.token;
    if (name === 'expiredLink') await vs.access.db.run('UPDATE share_links SET expires = ? WHERE id = ?', [Date.now() - 1000, l.body.id]);
    if (name === 'revokedLink') expect((await as('owner', 'DELETE', `/api/workspaces/${W}/links/${l.body.id}`)).status).toBe(200);
  }
}, 120_000);

afterAll(async () => {
  await srv?.close();
  await closeDbFixture();
  fs.rmSync(tmp, { recursive: true, force: true });
});

// ------------------------------------------------------------------ the matrix
type Expect = number | number[];
interface Case { url: (who: Who) => string | Promise<string>; body?: (who: Who) => unknown | Promise<unknown>; headers?: Record<string, string>; expect: Record<Who, Expect> }

const all = (s: Expect): Record<Who, Expect> => Object.fromEntries(WHO.map((w) => [w, s])) as Record<Who, Expect>;
const by = (m: Partial<Record<Who, Expect>>, rest: Expect): Record<Who, Expect> => ({ ...all(rest), ...m });
/** Workspace readers: members, owner, admin and valid links; the rest do not see it. */
const wsRead = (ok: Expect) => by({ viewer: ok, editor: ok, owner: ok, admin: ok, viewLink: ok, editLink: ok }, 404);
/** Element writers: editors (members and links), owner, admin; viewers are refused; others do not see it. */
const wsWrite = (ok: Expect) => by({ viewer: 403, viewLink: 403, editor: ok, owner: ok, admin: ok, editLink: ok }, 404);
/** Owner-only routes that need a login (links carry no user: 401). */
const wsOwnerUser = (ok: Expect) => by({ owner: ok, admin: ok, viewer: 403, editor: 403, stranger: 404 }, 401);
/** The private dataset: its owner, grantees, admins, and the workspace's valid links (view through the owner). */
const dsRead = (ok: Expect) => by({ viewer: ok, editor: ok, owner: ok, admin: ok, viewLink: ok, editLink: ok }, 404);
const userOnly = (ok: Expect) => by({ stranger: ok, viewer: ok, editor: ok, owner: ok, admin: ok }, 401);
const dsAdmin = (ok: Expect) => by({ owner: ok, admin: ok, viewer: 403, editor: 403, stranger: 404 }, 401);

let seq = 0;
const freshWs = async () => (await as('owner', 'POST', '/api/workspaces', { json: { name: `fresh ${++seq}`, datasets: [DS] } })).body.id as string;
const note = (title = 'note') => ({ kind: 'annotation', data: { title, text: 'looks wrong', target: { type: 'point', position: [637100, 849100, 420] } } });
async function freshElement(): Promise<{ id: string; version: number }> {
  const r = await as('owner', 'POST', `/api/workspaces/${W}/elements`, { json: note() });
  return { id: r.body.id, version: r.body.version };
}
async function ownJob(): Promise<string> {
  const r = await as('owner', 'POST', '/processes/sor-layer/execution', { json: { inputs: {} }, headers: { prefer: 'respond-async' } });
  expect(r.status).toBe(201);
  return r.body.jobID;
}
const tokenOf = async (who: Who) => (who in users ? (await as(who, 'POST', '/api/tokens', { json: { name: 'to revoke' } })).body.id : 'tnotoken1');

/** tus creation of a 100-byte upload (never sent: it stays 'uploading'). */
const TUS_CREATE = { 'tus-resumable': '1.0.0', 'upload-length': '100', 'upload-metadata': `filename ${Buffer.from('matrix.las').toString('base64')}` };
const MATRIX: Record<string, Case> = {
  'post /api/auth/login': { url: () => '/api/auth/login', body: () => ({ username: `nobody${++seq}`, password: 'wrong password' }), expect: all(401) },
  'post /api/auth/logout': { url: () => '/api/auth/logout', expect: userOnly(200) },
  'get /api/auth/me': { url: () => '/api/auth/me', expect: all(200) },
  'get /api/users': { url: () => '/api/users', expect: by({ admin: 200, stranger: 403, viewer: 403, editor: 403, owner: 403 }, 401) },
  'post /api/users': { url: () => '/api/users', body: () => ({ username: `made${++seq}`, password: 'made password 1' }), expect: by({ admin: 201, stranger: 403, viewer: 403, editor: 403, owner: 403 }, 401) },
  'delete /api/users/:user': {
    url: async (w) => `/api/users/${w === 'admin' ? (await vs.access.users.create({ username: `gone${++seq}`, password: 'gone password 1' })).id : users.stranger.id}`,
    expect: by({ admin: 200, stranger: 403, viewer: 403, editor: 403, owner: 403 }, 401),
  },
  'put /api/users/:user/role': { url: () => `/api/users/${users.stranger.id}/role`, body: () => ({ role: 'user' }), expect: by({ admin: 200, stranger: 403, viewer: 403, editor: 403, owner: 403 }, 401) },
  'get /api/users/by-name/:username': { url: () => '/api/users/by-name/viewer', expect: userOnly(200) },
  'put /api/auth/password': { url: () => '/api/auth/password', body: () => ({ current: 'not it at all', password: 'a new password 1' }), expect: userOnly(401) },
  'get /api/tokens': { url: () => '/api/tokens', expect: userOnly(200) },
  'post /api/tokens': { url: () => '/api/tokens', body: () => ({ name: 'matrix' }), expect: userOnly(201) },
  'delete /api/tokens/:token': { url: async (w) => `/api/tokens/${await tokenOf(w)}`, expect: userOnly(200) },
  'get /api/datasets/:id/access': { url: () => `/api/datasets/${DS}/access`, expect: dsAdmin(200) },
  'patch /api/datasets/:id/access': { url: () => `/api/datasets/${DS}/access`, body: () => ({ public: false }), expect: dsAdmin(200) },
  'put /api/datasets/:id/grants/:user': { url: () => `/api/datasets/${DS}/grants/${users.viewer.id}`, body: () => ({ level: 'view' }), expect: dsAdmin(200) },
  'delete /api/datasets/:id/grants/:user': { url: () => `/api/datasets/${DS}/grants/${users.stranger.id}`, expect: dsAdmin(200) },
  'get /api/workspaces': { url: () => '/api/workspaces', expect: userOnly(200) },
  'post /api/workspaces': { url: () => '/api/workspaces', body: () => ({ name: 'mine', datasets: [PUB] }), expect: userOnly(201) },
  'get /api/workspaces/:id': { url: () => `/api/workspaces/${W}`, expect: wsRead(200) },
  'patch /api/workspaces/:id': {
    url: () => `/api/workspaces/${W}`,
    body: async () => ({ version: Number((await vs.access.db.get<{ version: number }>('SELECT version FROM workspaces WHERE id = ?', [W]))!.version), renderConfig: { style: 'classification' } }),
    expect: wsWrite(200),
  },
  'delete /api/workspaces/:id': { url: async (w) => `/api/workspaces/${['owner', 'admin'].includes(w) ? await freshWs() : W}`, expect: by({ owner: 200, admin: 200, viewer: 403, editor: 403, stranger: 404 }, 401) },
  'put /api/workspaces/:id/datasets/:dataset': { url: () => `/api/workspaces/${W}/datasets/${PUB}`, expect: wsOwnerUser(200) },
  'delete /api/workspaces/:id/datasets/:dataset': { url: () => `/api/workspaces/${W}/datasets/${PUB}`, expect: wsOwnerUser(200) },
  'get /api/workspaces/:id/members': { url: () => `/api/workspaces/${W}/members`, expect: wsRead(200) },
  'put /api/workspaces/:id/members/:user': { url: () => `/api/workspaces/${W}/members/${users.editor.id}`, body: () => ({ level: 'edit' }), expect: wsOwnerUser(200) },
  'delete /api/workspaces/:id/members/:user': {
    url: async (w) => {
      if (['owner', 'admin'].includes(w)) { const ws2 = await freshWs(); await as('owner', 'PUT', `/api/workspaces/${ws2}/members/${users.stranger.id}`, { json: { level: 'view' } }); return `/api/workspaces/${ws2}/members/${users.stranger.id}`; }
      return `/api/workspaces/${W}/members/${users.owner.id}`;
    },
    expect: wsOwnerUser(200),
  },
  'get /api/workspaces/:id/elements': { url: () => `/api/workspaces/${W}/elements`, expect: wsRead(200) },
  'post /api/workspaces/:id/elements': { url: () => `/api/workspaces/${W}/elements`, body: () => note('from the matrix'), expect: wsWrite(201) },
  'get /api/workspaces/:id/elements/:element': { url: async () => `/api/workspaces/${W}/elements/${(await freshElement()).id}`, expect: wsRead(200) },
  'put /api/workspaces/:id/elements/:element': {
    url: async () => { const e = await freshElement(); cur = e; return `/api/workspaces/${W}/elements/${e.id}`; },
    body: () => ({ version: cur.version, data: note('edited').data }),
    expect: wsWrite(200),
  },
  'delete /api/workspaces/:id/elements/:element': { url: async () => { const e = await freshElement(); return `/api/workspaces/${W}/elements/${e.id}?version=${e.version}`; }, expect: wsWrite(200) },
  'get /api/workspaces/:id/events': { url: () => `/api/workspaces/${W}/events`, expect: wsRead(200) },
  'put /api/workspaces/:id/presence': { url: () => `/api/workspaces/${W}/presence`, body: () => ({ camera: { position: [637000, 849000, 600], target: [637100, 849100, 420] } }), expect: wsRead(200) },
  'get /api/workspaces/:id/presence': { url: () => `/api/workspaces/${W}/presence`, expect: wsRead(200) },
  'delete /api/workspaces/:id/presence': { url: () => `/api/workspaces/${W}/presence`, expect: wsRead(200) },
  'get /api/workspaces/:id/elements.geojson': { url: () => `/api/workspaces/${W}/elements.geojson`, expect: wsRead(200) },
  // Context files: the body is the file itself (a GeoJSON FeatureCollection sent as application/json).
  'get /api/workspaces/:id/context-files': { url: () => `/api/workspaces/${W}/context-files`, expect: wsRead(200) },
  'post /api/workspaces/:id/context-files': { url: () => `/api/workspaces/${W}/context-files?name=matrix`, body: () => CONTEXT_FILE, expect: wsWrite(201) },
  'get /api/workspaces/:id/context-files/:file': { url: freshContextFile, expect: wsRead(200) },
  'delete /api/workspaces/:id/context-files/:file': { url: freshContextFile, expect: wsWrite(200) },
  'get /api/workspaces/:id/links': { url: () => `/api/workspaces/${W}/links`, expect: wsOwnerUser(200) },
  'post /api/workspaces/:id/links': { url: () => `/api/workspaces/${W}/links`, body: () => ({ scope: 'view' }), expect: wsOwnerUser(201) },
  'delete /api/workspaces/:id/links/:link': {
    url: async () => `/api/workspaces/${W}/links/${(await as('owner', 'POST', `/api/workspaces/${W}/links`, { json: { scope: 'view' } })).body.id}`,
    expect: wsOwnerUser(200),
  },
  'post /api/share/open': { url: () => '/api/share/open', body: () => ({ token: links.viewLink }), expect: all(200) },
  'get /api/openapi.json': { url: () => '/api/openapi.json', expect: all(200) },
  'get /api/datasets': { url: () => '/api/datasets', expect: all(200) },
  'get /api/datasets/:id': { url: () => `/api/datasets/${DS}`, expect: dsRead(200) },
  'get /api/datasets/:id/hierarchy': { url: () => `/api/datasets/${DS}/hierarchy?root=r&depth=2`, expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/nodes/:key': { url: () => `/api/datasets/${DS}/v/${demoVersion}/nodes/r`, expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/layers/:layer/nodes/:key': { url: () => `/api/datasets/${DS}/v/${demoVersion}/layers/nolayer/nodes/r`, expect: by({ viewer: 404, editor: 404, owner: 404, admin: 404, viewLink: 404, editLink: 404 }, 404) },
  'get /api/datasets/:id/3dtiles/tileset.json': { url: () => `/api/datasets/${DS}/3dtiles/tileset.json`, expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/3dtiles/tiles/:key.glb': {
    // The tiles' version token comes from the current tileset (layers written by the matrix's jobs change it).
    url: async () => new URL((await as('owner', 'GET', `/api/datasets/${DS}/3dtiles/tileset.json`)).body.root.content.uri, `http://x/api/datasets/${DS}/3dtiles/tileset.json`).pathname,
    expect: dsRead(200),
  },
  // The workspace's view right (its datasets the caller may not view are left out of the answer).
  'get /api/workspaces/:id/3dtiles/tileset.json': { url: () => `/api/workspaces/${W}/3dtiles/tileset.json`, expect: wsRead(200) },
  // Context rasters (built once for DS on first use, as pipelines/context.json does): the dataset's rights.
  'get /api/datasets/:id/rasters': { url: () => `/api/datasets/${DS}/rasters`, expect: dsRead(200) },
  'get /api/datasets/:id/rasters/:name.tif': { url: async () => (await rastersOfDs()).dtm.geotiff, expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/rasters/:name/tiles/:z/:x/:y.png': { url: async () => (await rastersOfDs()).ortho.tiles.replace('{z}/{x}/{y}', '0/0/0'), expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/rasters/dtm/terrain/:z/:x/:y.f32': { url: async () => (await rastersOfDs()).dtm.terrain.replace('{z}/{x}/{y}', '0/0/0'), expect: dsRead(200) },
  'get /api/datasets/:id/export': { url: () => `/api/datasets/${DS}/export?format=las&bbox=637000,849000,0,637050,849050,10000&classes=2`, expect: dsRead(200) },
  'get /api/datasets/:id/v/:version/layers/:layer/regions': { url: () => `/api/datasets/${DS}/v/${demoVersion}/layers/nolayer/regions`, expect: by({ viewer: 404, editor: 404, owner: 404, admin: 404, viewLink: 404, editLink: 404 }, 404) },
  'get /api/query': { url: () => '/api/query?frame=wgs84&bbox=-180,-90,180,90', expect: all(200) },
  'get /api/datasets/:id/thumbnail': { url: () => `/api/datasets/${DS}/thumbnail`, expect: dsRead(200) },
  // Panoramas: every dataset drawn needs the caller's view right; the content URL checks it again.
  'get /api/panoramas': { url: () => `/api/panoramas?${panoramaQuery()}`, expect: dsRead(303) },
  'get /api/panoramas/v/:key.:ext': { url: async () => String((await as('owner', 'GET', `/api/panoramas?${panoramaQuery()}`)).headers.location), expect: dsRead(200) },
  'get /api/panoramas/pick': { url: () => `/api/panoramas/pick?${panoramaQuery()}&u=64&v=40`, expect: dsRead(200) },
  'get /api/panoramas/viewpoints': { url: () => `/api/panoramas/viewpoints?datasets=${DS}`, expect: dsRead(200) },
  // Uploads: a user's own (tus transfers: the uploader only; status and cancel: administrators too).
  'post /api/uploads': { url: () => '/api/uploads', headers: TUS_CREATE, expect: userOnly(201) },
  'patch /api/uploads/:id': { url: ownUpload, headers: { 'tus-resumable': '1.0.0', 'upload-offset': '0', 'content-type': 'application/offset+octet-stream' }, expect: by({ owner: 204, admin: 404, stranger: 404, viewer: 404, editor: 404 }, 401) },
  'get /api/uploads': { url: () => '/api/uploads', expect: userOnly(200) },
  'get /api/uploads/:id': { url: ownUpload, expect: by({ owner: 200, admin: 200, stranger: 404, viewer: 404, editor: 404 }, 401) },
  'delete /api/uploads/:id': { url: ownUpload, expect: by({ owner: 200, admin: 200, stranger: 404, viewer: 404, editor: 404 }, 401) },
  'get /': { url: () => '/', expect: all(200) },
  'get /openapi': { url: () => '/openapi', expect: all(200) },
  'all /openapi': { url: () => '/openapi', expect: all(405) },
  'get /conformance': { url: () => '/conformance', expect: all(200) },
  'all /conformance': { url: () => '/conformance', expect: all(405) },
  'get /processes': { url: () => '/processes', expect: all(200) },
  'all /processes': { url: () => '/processes', expect: all(405) },
  'get /processes/:processId': { url: () => '/processes/sor-layer', expect: all(200) },
  'all /processes/:processId': { url: () => '/processes/sor-layer', expect: all(405) },
  // Reading the private dataset needs view rights (else it does not exist), writing a layer edit rights.
  'post /processes/:processId/execution': {
    url: () => '/processes/sor-layer/execution', body: () => ({ inputs: {} }), headers: { prefer: 'respond-async' },
    expect: by({ owner: 201, admin: 201, editor: 201, viewer: 403, stranger: 404 }, 401),
  },
  'all /processes/:processId/execution': { url: () => '/processes/sor-layer/execution', expect: all(405) },
  'get /jobs': { url: () => '/jobs', expect: all(200) },
  'all /jobs': { url: () => '/jobs', expect: all(405) },
  'get /jobs/:jobId': { url: async () => `/jobs/${await ownJob()}`, expect: by({ owner: 200, admin: 200 }, 404) },
  'delete /jobs/:jobId': { url: async () => `/jobs/${await ownJob()}`, expect: by({ owner: 200, admin: 200 }, 404) },
  'all /jobs/:jobId': { url: async () => `/jobs/${await ownJob()}`, expect: all(405) },
  'get /jobs/:jobId/results': { url: async () => `/jobs/${await ownJob()}`.concat('/results'), expect: by({ owner: [200, 404], admin: [200, 404] }, 404) },
  'all /jobs/:jobId/results': { url: async () => `/jobs/${await ownJob()}/results`, expect: all(405) },
  'post /jobs/:jobId/pause': { url: async () => `/jobs/${await ownJob()}/pause`, expect: by({ owner: [200, 409], admin: [200, 409] }, 404) },
  'all /jobs/:jobId/pause': { url: async () => `/jobs/${await ownJob()}/pause`, expect: all(405) },
  'post /jobs/:jobId/resume': { url: async () => `/jobs/${await ownJob()}/resume`, expect: by({ owner: [200, 409], admin: [200, 409] }, 404) },
  'all /jobs/:jobId/resume': { url: async () => `/jobs/${await ownJob()}/resume`, expect: all(405) },
  'all /processes/{*rest},/jobs/{*rest}': { url: () => '/processes/sor-layer/nothing/here', expect: all(404) },
  'get /{*path}': { url: () => '/', expect: all(200) },
};
let cur = { id: '', version: 0 };
const CONTEXT_FILE = { type: 'FeatureCollection', features: [{ type: 'Feature', properties: {}, geometry: { type: 'Point', coordinates: [-123.07, 44.05] } }] };
async function freshContextFile(): Promise<string> {
  const r = await as('owner', 'POST', `/api/workspaces/${W}/context-files?name=matrix`, { json: CONTEXT_FILE });
  expect(r.status).toBe(201);
  return r.body.url;
}
async function ownUpload(): Promise<string> {
  const r = await as('owner', 'POST', '/api/uploads', { headers: TUS_CREATE });
  expect(r.status).toBe(201);
  return String(r.headers.location);
}

/** Every route of the app, as "method path" (the `_all` fallbacks as "all path"). */
function appRoutes(): string[] {
  const out: string[] = [];
  const walk = (stack: any[]) => {
    for (const l of stack) {
      if (l.route) {
        for (const m of Object.keys(l.route.methods)) out.push(`${m === '_all' ? 'all' : m} ${[l.route.path].flat().join(',')}`);
      } else if (l.handle?.stack) walk(l.handle.stack);
    }
  };
  walk((vs.app as any).router.stack);
  return out;
}

describe('authorization matrix', () => {
  it('covers every route of the server', () => {
    expect(appRoutes().sort()).toEqual(Object.keys(MATRIX).sort());
  });

  it('answers each principal exactly as it should, on every route', async () => {
    const wrong: string[] = [];
    for (const [key, c] of Object.entries(MATRIX)) {
      const method = key.split(' ')[0];
      for (const who of WHO) {
        const url = await c.url(who);
        const verb = method === 'all' ? 'PATCH' : method.toUpperCase();
        const body = await c.body?.(who);
        const r = await as(who, verb, url, { ...(body !== undefined ? { json: body } : {}), headers: c.headers });
        const want = [c.expect[who]].flat();
        if (!want.includes(r.status)) wrong.push(`${key} as ${who}: ${r.status} (want ${want.join('/')}) ${r.text.slice(0, 160)}`);
        if (r.status >= 400 && r.body && !r.text.startsWith('<')) {
          // Errors are JSON with a stable code and no internals.
          expect(r.text).not.toMatch(/\n\s+at |SQLITE|sqlite_|SELECT |\/tmp\//);
        }
      }
    }
    expect(wrong).toEqual([]);
  }, 300_000);

  it('lists show only what the principal may see', async () => {
    const ids = async (who: Who) => (await as(who, 'GET', '/api/datasets')).body.datasets.map((d: { id: string }) => d.id).sort();
    expect(await ids('anonymous')).toEqual([PUB]);
    expect(await ids('stranger')).toEqual([PUB]);
    expect(await ids('viewer')).toEqual([DS, PUB]);
    expect(await ids('viewLink')).toEqual([DS, PUB]);
    expect(await ids('revokedLink')).toEqual([PUB]);
    const q = await as('anonymous', 'GET', '/api/query?frame=wgs84&bbox=-180,-90,180,90');
    expect(q.body.datasets.map((d: { id: string }) => d.id)).not.toContain(DS);
    expect((await as('stranger', 'GET', '/api/workspaces')).body.workspaces.map((w: { id: string }) => w.id)).not.toContain(W);
    expect((await as('editor', 'GET', '/api/workspaces')).body.workspaces.map((w: { id: string }) => w.id)).toContain(W);
    // A private dataset's node payloads are never marked for shared caches.
    expect((await as('owner', 'GET', `/api/datasets/${DS}/v/${demoVersion}/nodes/r`)).headers['cache-control']).toMatch(/^private/);
    expect((await as('anonymous', 'GET', `/api/datasets/${DS}`)).body).toEqual({ error: { code: 'dataset_not_found', message: `no dataset "${DS}"` } });
  });

  it('a link never grants more than its creator has: a link made by someone who lost the workspace stops working', async () => {
    const ws2 = await freshWs();
    const l = (await as('owner', 'POST', `/api/workspaces/${ws2}/links`, { json: { scope: 'view' } })).body.token;
    expect((await request('GET', `/api/workspaces/${ws2}`, { headers: { 'x-vantage-share': l } })).status).toBe(200);
    await vs.access.db.run('UPDATE workspaces SET owner_id = ? WHERE id = ?', [users.admin.id, ws2]); // ownership moved on
    expect((await request('GET', `/api/workspaces/${ws2}`, { headers: { 'x-vantage-share': l } })).status).toBe(404);
    // And a link's dataset rights follow its creator's: the editor shares a workspace over the dataset, then
    // loses the grant: the link no longer shows the dataset (the workspace itself stays visible).
    const ews = (await as('editor', 'POST', '/api/workspaces', { json: { name: 'editor shares', datasets: [DS] } })).body.id;
    const el = (await as('editor', 'POST', `/api/workspaces/${ews}/links`, { json: { scope: 'edit' } })).body.token;
    const viaLink = (p: string) => request('GET', p, { headers: { 'x-vantage-share': el } });
    expect((await viaLink(`/api/datasets/${DS}`)).status).toBe(200);
    // Links give viewing of datasets only, even edit links: a layer cannot be written through one.
    expect((await request('POST', '/processes/sor-layer/execution', { json: { inputs: {} }, headers: { 'x-vantage-share': el } })).status).toBe(401);
    await vs.access.datasets.revoke(DS, users.editor.id);
    try {
      expect((await viaLink(`/api/datasets/${DS}`)).status).toBe(404);
      expect((await viaLink(`/api/workspaces/${ews}`)).status).toBe(200);
    } finally {
      await vs.access.datasets.grant(DS, users.editor.id, 'edit', null);
    }
  });
});

describe('sessions, CSRF and login', () => {
  async function login(username: string, password: string): Promise<{ cookie: string; csrf: string; status: number }> {
    const r = await request('POST', '/api/auth/login', { json: { username, password } });
    const setCookie = String(r.headers['set-cookie'] ?? '');
    return { status: r.status, cookie: setCookie.split(';')[0], csrf: r.body?.csrfToken };
  }

  it('sets an HttpOnly SameSite session cookie; state changes need the CSRF header; other origins are refused', async () => {
    const r = await request('POST', '/api/auth/login', { json: { username: 'owner', password: 'owner password 42' } });
    expect(r.status).toBe(200);
    expect(String(r.headers['set-cookie'])).toMatch(/^vantage_session=vs_[A-Za-z0-9_-]+; Path=\/; HttpOnly; SameSite=Strict; Max-Age=\d+/);
    const cookie = String(r.headers['set-cookie']).split(';')[0];
    const me = await request('GET', '/api/auth/me', { headers: { cookie } });
    expect(me.body.user.username).toBe('owner');
    expect(me.body.csrfToken).toBe(r.body.csrfToken);
    const body = { json: { name: 'via cookie' } };
    expect((await request('POST', '/api/workspaces', { ...body, headers: { cookie } })).body.error.code).toBe('csrf');
    expect((await request('POST', '/api/workspaces', { ...body, headers: { cookie, 'x-csrf-token': 'vc_wrong' } })).status).toBe(403);
    expect((await request('POST', '/api/workspaces', { ...body, headers: { cookie, 'x-csrf-token': r.body.csrfToken, origin: 'https://evil.example' } })).status).toBe(403);
    expect((await request('POST', '/api/workspaces', { ...body, headers: { cookie, 'x-csrf-token': r.body.csrfToken } })).status).toBe(201);
    expect((await request('POST', '/api/auth/logout', { headers: { cookie, 'x-csrf-token': r.body.csrfToken } })).status).toBe(200);
    expect((await request('GET', '/api/auth/me', { headers: { cookie } })).body.user).toBeNull();
  });

  it('changes a password: the old one stops working, other sessions and API tokens end; disabled users are locked out', async () => {
    const u = await vs.access.users.create({ username: 'changer', password: 'first password 1' });
    const first = await login('changer', 'first password 1');
    const elsewhere = await login('changer', 'first password 1');
    const token = (await vs.access.users.createToken(u.id, 'x')).token;
    const me = async (h: Record<string, string>) => (await request('GET', '/api/auth/me', { headers: h })).body.user?.username ?? null;
    expect(await me({ authorization: `Bearer ${token}` })).toBe('changer');
    const r = await request('PUT', '/api/auth/password', { json: { current: 'first password 1', password: 'second password 2' }, headers: { cookie: first.cookie, 'x-csrf-token': first.csrf } });
    expect(r.status).toBe(200);
    // The session that made the change goes on; every other credential of the user ends.
    expect(await me({ cookie: first.cookie })).toBe('changer');
    expect(await me({ cookie: elsewhere.cookie })).toBeNull();
    expect(await me({ authorization: `Bearer ${token}` })).toBeNull();
    expect(await vs.access.users.tokens(u.id)).toEqual([]);
    // A change made with an API token keeps that token, and ends the sessions.
    const t2 = await vs.access.users.createToken(u.id, 'script');
    const t3 = await vs.access.users.createToken(u.id, 'other');
    const viaToken = await request('PUT', '/api/auth/password', { json: { current: 'second password 2', password: 'third password 3' }, headers: { authorization: `Bearer ${t2.token}` } });
    expect(viaToken.status).toBe(200);
    expect(await me({ authorization: `Bearer ${t2.token}` })).toBe('changer');
    expect(await me({ authorization: `Bearer ${t3.token}` })).toBeNull();
    expect(await me({ cookie: first.cookie })).toBeNull();
    expect((await login('changer', 'first password 1')).status).toBe(401);
    expect((await login('changer', 'second password 2')).status).toBe(401);
    expect((await login('changer', 'third password 3')).status).toBe(200);
    expect((await as('admin', 'DELETE', `/api/users/${u.id}`)).status).toBe(200);
    expect((await login('changer', 'third password 3')).status).toBe(401);
    expect(await me({ authorization: `Bearer ${t2.token}` })).toBeNull();
  });

  it('rate-limits failed logins per user name, with Retry-After', async () => {
    await vs.access.users.create({ username: 'target', password: 'target password 1' });
    for (let i = 0; i < 5; i++) expect((await login('target', `wrong ${i}`)).status).toBe(401);
    const blocked = await request('POST', '/api/auth/login', { json: { username: 'target', password: 'target password 1' } });
    expect(blocked.status).toBe(429);
    expect(blocked.body.error.code).toBe('rate_limited');
    expect(Number(blocked.headers['retry-after'])).toBeGreaterThan(0);
    // Someone else can still log in.
    expect((await login('viewer', 'viewer password 42')).status).toBe(200);
  });

  it('200 parallel wrong passwords for one name, over two server processes: at most 5 are checked, the rest get 429', async () => {
    await vs.access.users.create({ username: 'racer', password: 'racer password 1' });
    // A second server process on the same access database.
    const child = (await import('node:child_process')).spawn(process.execPath, ['--import', 'tsx', path.join(REPO_ROOT, 'tests/fixtures/access-server.ts'), accessDb ?? path.join(storeDir, 'access.sqlite')], { stdio: ['ignore', 'pipe', 'inherit'], cwd: REPO_ROOT });
    try {
      const other = await new Promise<number>((resolve, reject) => {
        child.stdout!.once('data', (d: Buffer) => resolve(Number(d.toString().trim())));
        child.once('exit', (code) => reject(new Error(`the second server exited (${code})`)));
      });
      const statuses = await Promise.all(Array.from({ length: 200 }, (_, i) =>
        request('POST', '/api/auth/login', { json: { username: 'racer', password: `wrong ${i}` }, port: i % 2 ? other : srv.port }).then((r) => r.status)));
      const n = (st: number) => statuses.filter((x) => x === st).length;
      expect(n(401) + n(429)).toBe(200);
      // A 401 is an attempt that reached the password hash: no more than the limit, whatever the timing.
      expect(n(401)).toBeLessThanOrEqual(5);
      expect(n(429)).toBeGreaterThanOrEqual(195);
      expect(Number((await vs.access.db.get<{ n: number }>("SELECT count(*) AS n FROM login_failures WHERE key = 'u:racer'"))!.n)).toBe(n(401));
      // The right password is refused too now (the name is locked), on both processes.
      for (const port of [srv.port, other]) expect((await request('POST', '/api/auth/login', { json: { username: 'racer', password: 'racer password 1' }, port })).status).toBe(429);
    } finally {
      child.kill('SIGTERM');
    }
  });

  it('stores passwords as salted scrypt hashes and tokens only as hashes', async () => {
    const rows = (await vs.access.db.all<{ password_hash: string }>('SELECT password_hash FROM users')).map((r) => r.password_hash);
    expect(rows.every((h) => /^scrypt\$32768\$8\$1\$[A-Za-z0-9_-]{22}\$[A-Za-z0-9_-]{43}$/.test(h))).toBe(true);
    expect(new Set(rows.map((h) => h.split('$')[4])).size).toBe(rows.length);
    const stored = (await vs.access.db.all<{ token_hash: string }>('SELECT token_hash FROM api_tokens')).map((r) => r.token_hash);
    expect(stored.some((h) => h === users.owner.token)).toBe(false);
    expect(stored.every((h) => /^[0-9a-f]{64}$/.test(h))).toBe(true);
  });
});

describe('finding users to share with', () => {
  it('any user finds another by username (id and names, not the role); the rights of a dataset name their users', async () => {
    const r = await as('stranger', 'GET', '/api/users/by-name/editor');
    expect(r.status).toBe(200);
    expect(r.body).toEqual({ id: users.editor.id, username: 'editor', displayName: 'editor' });
    expect((await as('stranger', 'GET', '/api/users/by-name/nobody-here')).body.error.code).toBe('not_found');
    expect((await as('stranger', 'GET', '/api/users/by-name/%20bad')).status).toBe(400);
    const acl = await as('owner', 'GET', `/api/datasets/${DS}/access`);
    expect(acl.body.ownerName).toBe('owner');
    expect(acl.body.grants).toEqual(expect.arrayContaining([{ user: users.viewer.id, username: 'viewer', level: 'view' }]));
  });

  it('an administrator changes another user\'s role, not their own', async () => {
    const u = await vs.access.users.create({ username: `promoted${++seq}`, password: 'promoted password 1' });
    const r = await as('admin', 'PUT', `/api/users/${u.id}/role`, { json: { role: 'admin' } });
    expect(r.status).toBe(200);
    expect(r.body).toMatchObject({ id: u.id, role: 'admin' });
    expect((await vs.access.users.get(u.id))!.role).toBe('admin');
    expect((await as('admin', 'PUT', `/api/users/${u.id}/role`, { json: { role: 'root' } })).status).toBe(400);
    const self = await as('admin', 'PUT', `/api/users/${users.admin.id}/role`, { json: { role: 'user' } });
    expect(self.status).toBe(400);
    expect(self.body.error.message).toBe('you cannot change your own role');
    expect((await as('admin', 'PUT', '/api/users/unobody1/role', { json: { role: 'user' } })).status).toBe(404);
  });
});

describe('workspaces', () => {
  it('refuses a stale version with 409 and the current element', async () => {
    const e = await freshElement();
    const url = `/api/workspaces/${W}/elements/${e.id}`;
    const a = await as('owner', 'PUT', url, { json: { version: e.version, data: note('first').data } });
    expect(a.status).toBe(200);
    const b = await as('editor', 'PUT', url, { json: { version: e.version, data: note('second').data } });
    expect(b.status).toBe(409);
    expect(b.body.error.code).toBe('version_conflict');
    expect(b.body.error.current).toMatchObject({ id: e.id, version: e.version + 1, data: { title: 'first' } });
  });

  it('ten users editing one workspace at once lose no update and converge on the same state', async () => {
    const ws10 = await freshWs();
    const ten = [];
    for (let i = 0; i < 10; i++) {
      const u = await vs.access.users.create({ username: `crowd${i}`, password: `crowd password ${i}` });
      await as('owner', 'PUT', `/api/workspaces/${ws10}/members/${u.id}`, { json: { level: 'edit' } });
      ten.push({ token: (await vs.access.users.createToken(u.id, 'crowd')).token, i });
    }
    const shared = (await as('owner', 'POST', `/api/workspaces/${ws10}/elements`, { json: { kind: 'annotation', data: { title: 'count 0', target: { type: 'point', position: [0, 0, 0] } } } })).body.id;
    // Each client subscribes to the change stream, then adds 5 own elements and increments a shared counter
    // 5 times with compare-and-set (re-reading on 409), all concurrently.
    const streams = ten.map((t) => openStream(`/api/workspaces/${ws10}/events?since=0`, { authorization: `Bearer ${t.token}` }));
    await Promise.all(streams.map((s) => s.ready));
    let conflicts = 0;
    await Promise.all(ten.map(async (t) => {
      const h = { authorization: `Bearer ${t.token}` };
      for (let k = 0; k < 5; k++) {
        const c = await request('POST', `/api/workspaces/${ws10}/elements`, { json: { kind: 'annotation', data: { title: `u${t.i} #${k}`, target: { type: 'point', position: [t.i, k, 0] } } }, headers: h });
        expect(c.status).toBe(201);
        for (;;) {
          const cur = (await request('GET', `/api/workspaces/${ws10}/elements/${shared}`, { headers: h })).body;
          const n = Number(cur.data.title.split(' ')[1]);
          const u = await request('PUT', `/api/workspaces/${ws10}/elements/${shared}`, { json: { version: cur.version, data: { ...cur.data, title: `count ${n + 1}` } }, headers: h });
          if (u.status === 200) break;
          expect(u.status).toBe(409);
          conflicts++;
        }
      }
    }));
    const final = (await as('owner', 'GET', `/api/workspaces/${ws10}`)).body;
    expect(final.elements).toHaveLength(51);
    const counter = final.elements.find((e: { id: string }) => e.id === shared);
    expect(counter.data.title).toBe('count 50'); // no lost update
    expect(counter.version).toBe(51);
    expect(conflicts).toBeGreaterThan(0); // they really raced
    // Every client's stream converges on the same state within a second.
    const t0 = Date.now();
    await Promise.all(streams.map((s) => s.until((st) => st.size === 51 && st.get(shared)?.version === 51, 5_000)));
    expect(Date.now() - t0).toBeLessThan(2_000);
    const views = streams.map((s) => JSON.stringify([...s.state.entries()].sort()));
    expect(new Set(views).size).toBe(1);
    for (const s of streams) s.close();
  }, 120_000);

  it('a reconnecting stream resumes after Last-Event-ID: nothing missed, nothing twice', async () => {
    const ws3 = await freshWs();
    expect((await as('editor', 'POST', `/api/workspaces/${ws3}/elements`, { json: note('one') })).status).toBe(404); // not a member of ws3
    await as('owner', 'PUT', `/api/workspaces/${ws3}/members/${users.viewer.id}`, { json: { level: 'view' } });
    const first = openStream(`/api/workspaces/${ws3}/events`, headersOf('viewer'));
    await first.ready;
    const a = (await as('owner', 'POST', `/api/workspaces/${ws3}/elements`, { json: note('a') })).body;
    await first.until((st) => st.has(a.id), 3_000);
    const lastId = first.lastId();
    first.close();
    // While disconnected: two more changes.
    const b = (await as('owner', 'POST', `/api/workspaces/${ws3}/elements`, { json: note('b') })).body;
    await as('owner', 'DELETE', `/api/workspaces/${ws3}/elements/${a.id}?version=${a.version}`);
    const again = openStream(`/api/workspaces/${ws3}/events`, { ...headersOf('viewer'), 'last-event-id': String(lastId) });
    await again.until((st) => st.has(b.id), 3_000);
    expect(again.seen).toEqual(['element.created', 'element.deleted']);
    again.close();
  });

  it('a replay of 2,500 missed changes sends them all, then goes live: changes made during the replay come once, in order', async () => {
    const ws4 = await freshWs();
    const owner = { user: { id: users.owner.id, username: 'owner', displayName: 'owner', role: 'user' as const }, link: null, via: 'token' as const };
    // 2,500 changes before the client connects (one write transaction of rows and their events, so that it is quick).
    const wsv = vs.access.workspaces;
    await wsv.write(async (tx) => {
      for (let i = 0; i < 2_500; i++) {
        const t = new Date().toISOString(), id = `eold${i}`, data = { title: `old ${i}`, target: { type: 'point', position: [i, 0, 0] } };
        await tx.run("INSERT INTO elements (id, workspace_id, kind, data, version, created_by, updated_by, created, updated) VALUES (?, ?, 'annotation', ?, 1, ?, ?, ?, ?)", [id, ws4, JSON.stringify(data), owner.user.id, owner.user.id, t, t]);
        await wsv.event(tx, ws4, 'element.created', { element: { id, workspaceId: ws4, kind: 'annotation', data, version: 1, createdBy: owner.user.id, updatedBy: owner.user.id, created: t, updated: t } }, owner.user.id);
      }
    });
    await vs.access.hub.poll(); // the hub moves past them (it does whenever anyone follows any workspace)
    const s = openStream(`/api/workspaces/${ws4}/events?since=0`, headersOf('owner'));
    await s.ready;
    // While the replay runs: more changes, over HTTP and straight into the database (as another process).
    const during = Promise.all(Array.from({ length: 10 }, (_, i) => as('owner', 'POST', `/api/workspaces/${ws4}/elements`, { json: note(`during ${i}`) })));
    for (let i = 0; i < 10; i++) await vs.access.workspaces.createElement(owner, ws4, 'annotation', { title: `other process ${i}`, target: { type: 'point', position: [i, 1, 0] } });
    await during;
    const want = (await vs.access.db.all<{ seq: number }>('SELECT seq FROM changes WHERE workspace_id = ? ORDER BY seq', [ws4])).map((r) => Number(r.seq));
    expect(want.length).toBe(1 + 2_500 + 20);
    await s.until(() => s.seqs.length >= want.length, 10_000).catch(() => {});
    // And live afterwards.
    const after = (await as('owner', 'POST', `/api/workspaces/${ws4}/elements`, { json: note('after') })).body;
    await s.until((st) => st.has(after.id), 3_000);
    s.close();
    const all = [...want, Number((await vs.access.db.get<{ s: number }>('SELECT max(seq) AS s FROM changes WHERE workspace_id = ?', [ws4]))!.s)];
    expect(s.seqs).toEqual(all); // every change, once, in order
    expect(s.state.size).toBe(2_521);
  });

  it('computes measurements: distance, area, volume against a base, height profile', async () => {
    const post = (data: unknown) => as('owner', 'POST', `/api/workspaces/${W}/elements`, { json: { kind: 'measurement', data } });
    const d = await post({ type: 'distance', points: [[637000, 849000, 400], [637003, 849004, 400], [637003, 849004, 412]] });
    expect(d.status).toBe(201);
    expect(d.body.result).toMatchObject({ length3d: 17, lengthXY: 5, segments: [5, 12], heightDifference: 12 });
    const a = await post({ type: 'area', polygon: [[637000, 849000, 0], [637010, 849000, 0], [637010, 849020, 0], [637000, 849020, 0]] });
    expect(a.body.result).toMatchObject({ areaXY: 200, perimeterXY: 60 });
    // Volume above the lowest point, checked against the same computation done here from the store.
    const poly = [[637000, 849000, 0], [637300, 849000, 0], [637300, 849300, 0], [637000, 849300, 0]];
    const v = await post({ type: 'volume', dataset: DS, polygon: poly, base: { type: 'plane', z: 400 }, cellSize: 10 });
    expect(v.status).toBe(201);
    const { volume } = await import('@vantage/measure');
    const ref = await volume(vs.store, vs.store.getDataset(DS)!, poly as [number, number, number][], { type: 'plane', z: 400 }, 10);
    expect(v.body.result.above).toBeCloseTo(ref.above, 6);
    expect(v.body.result.cells).toBe(900);
    expect(v.body.result.above).toBeGreaterThan(0);
    const p = await post({ type: 'profile', dataset: DS, line: [[637000, 849000, 0], [637300, 849300, 0]], width: 4 });
    expect(p.body.result.points).toBeGreaterThan(50);
    expect(p.body.result.length).toBeCloseTo(Math.hypot(300, 300), 6);
    const st = p.body.result.station as number[];
    expect(st.every((x, i) => i === 0 || x >= st[i - 1])).toBe(true);
    expect((p.body.result.offset as number[]).every((o) => Math.abs(o) <= 2)).toBe(true);
    // A dataset outside the workspace (or unseen) cannot be measured.
    expect((await post({ type: 'profile', dataset: PUB, line: [[0, 0, 0], [1, 1, 0]], width: 1 })).status).toBe(400);
    expect((await as('editor', 'POST', `/api/workspaces/${W}/elements`, { json: { kind: 'measurement', data: { type: 'profile', dataset: 'nope', line: [[0, 0, 0], [1, 1, 0]], width: 1 } } })).status).toBe(404);
  });

  it('an edit link opened by a logged-in user joins the workspace; a view link shows it as the owner left it', async () => {
    const ws2 = await freshWs();
    await as('owner', 'PATCH', `/api/workspaces/${ws2}`, { json: { version: 1, renderConfig: { style: 'elevation', pointBudget: 2_000_000 } } });
    const view = (await as('owner', 'POST', `/api/workspaces/${ws2}/links`, { json: { scope: 'view' } })).body.token;
    const edit = (await as('owner', 'POST', `/api/workspaces/${ws2}/links`, { json: { scope: 'edit' } })).body.token;
    const v = await request('POST', '/api/share/open', { json: { token: view } });
    expect(v.body).toMatchObject({ scope: 'view', joined: false, workspace: { id: ws2, renderConfig: { style: 'elevation', pointBudget: 2_000_000 } } });
    const j = await as('stranger', 'POST', '/api/share/open', { json: { token: edit } });
    expect(j.body).toMatchObject({ scope: 'edit', joined: true });
    expect((await as('stranger', 'POST', `/api/workspaces/${ws2}/elements`, { json: note('joined') })).status).toBe(201);
    expect((await as('stranger', 'GET', '/api/workspaces')).body.workspaces.map((w: { id: string }) => w.id)).toContain(ws2);
    expect((await request('POST', '/api/share/open', { json: { token: 'vl_' + 'A'.repeat(43) } })).status).toBe(404);
  });
});

describe('change streams end with the credential', () => {
  /** A fresh user, a member (view) of a fresh workspace, with an API token. */
  async function member(): Promise<{ id: string; name: string; token: string; tokenId: string; ws: string }> {
    const name = `streamer${++seq}`;
    const u = await vs.access.users.create({ username: name, password: `${name} password` });
    const t = await vs.access.users.createToken(u.id, 'stream');
    const ws = await freshWs();
    expect((await as('owner', 'PUT', `/api/workspaces/${ws}/members/${u.id}`, { json: { level: 'view' } })).status).toBe(200);
    return { id: u.id, name, token: t.token, tokenId: t.id, ws };
  }
  /** The stream ends, telling why, and has carried nothing after the end. */
  async function endsWith(s: ReturnType<typeof openStream>, code: string, ms = 1_000): Promise<void> {
    await Promise.race([s.ended, new Promise((_, reject) => setTimeout(() => reject(new Error(`stream still open after ${ms} ms (want ${code})`)), ms))]);
    expect(s.endedWith()?.code).toBe(code);
    expect(s.seen.at(-1)).toBe('access.ended');
  }

  it('a revoked share link, a disabled user, a logout, a revoked token, a removed member: each stream ends at once, saying why', async () => {
    // Share link.
    const lws = await freshWs();
    const link = (await as('owner', 'POST', `/api/workspaces/${lws}/links`, { json: { scope: 'view' } })).body;
    const byLink = openStream(`/api/workspaces/${lws}/events`, { 'x-vantage-share': link.token });
    // User disabled (streaming with a token).
    const d = await member();
    const byDisabled = openStream(`/api/workspaces/${d.ws}/events`, { authorization: `Bearer ${d.token}` });
    // Logout (streaming with the session cookie).
    const o = await member();
    const li = await request('POST', '/api/auth/login', { json: { username: o.name, password: `${o.name} password` } });
    const cookie = String(li.headers['set-cookie']).split(';')[0];
    const bySession = openStream(`/api/workspaces/${o.ws}/events`, { cookie });
    // Token revoked.
    const t = await member();
    const byToken = openStream(`/api/workspaces/${t.ws}/events`, { authorization: `Bearer ${t.token}` });
    // Membership removed.
    const m = await member();
    const byMember = openStream(`/api/workspaces/${m.ws}/events`, { authorization: `Bearer ${m.token}` });
    const all = [byLink, byDisabled, bySession, byToken, byMember];
    await Promise.all(all.map((s) => s.ready));

    expect((await as('owner', 'DELETE', `/api/workspaces/${lws}/links/${link.id}`)).status).toBe(200);
    await endsWith(byLink, 'link_revoked');
    expect((await as('admin', 'DELETE', `/api/users/${d.id}`)).status).toBe(200);
    await endsWith(byDisabled, 'user_disabled');
    expect((await request('POST', '/api/auth/logout', { headers: { cookie, 'x-csrf-token': li.body.csrfToken } })).status).toBe(200);
    await endsWith(bySession, 'session_ended');
    expect((await request('DELETE', `/api/tokens/${t.tokenId}`, { headers: { authorization: `Bearer ${t.token}` } })).status).toBe(200);
    await endsWith(byToken, 'token_revoked');
    expect((await as('owner', 'DELETE', `/api/workspaces/${m.ws}/members/${m.id}`)).status).toBe(200);
    await endsWith(byMember, 'access_removed');
    // What the owner writes afterwards reaches none of them.
    for (const w of [lws, d.ws, o.ws, t.ws, m.ws]) expect((await as('owner', 'POST', `/api/workspaces/${w}/elements`, { json: note('after the end') })).status).toBe(201);
    await new Promise((r) => setTimeout(r, 300));
    for (const s of all) expect(s.seen).toEqual(['access.ended']);
    expect(vs.access.streams.size).toBe(0);
  });

  it('a credential ended by another process (no event, no local call) ends the stream within the re-check interval', async () => {
    const t = await member();
    const byToken = openStream(`/api/workspaces/${t.ws}/events`, { authorization: `Bearer ${t.token}` });
    const lws = await freshWs();
    const link = (await as('owner', 'POST', `/api/workspaces/${lws}/links`, { json: { scope: 'view' } })).body;
    const byLink = openStream(`/api/workspaces/${lws}/events`, { 'x-vantage-share': link.token });
    await Promise.all([byToken.ready, byLink.ready]);
    // Straight into the database, as another server process (or time passing: the link expires) would.
    await vs.access.db.run('DELETE FROM api_tokens WHERE id = ?', [t.tokenId]);
    await vs.access.db.run('UPDATE share_links SET expires = ? WHERE id = ?', [Date.now() - 1, link.id]);
    const ms = vs.access.streams.checkMs * 2 + 500;
    await Promise.all([endsWith(byToken, 'token_revoked', ms), endsWith(byLink, 'link_revoked', ms)]);
  });

  it('in a burst of changes, a token revoked by another process ends the stream at the next change: nothing committed after it is sent', async () => {
    const t = await member();
    const s = openStream(`/api/workspaces/${t.ws}/events`, { authorization: `Bearer ${t.token}` });
    await s.ready;
    const burst = (n: number, tag: string) => Promise.all(Array.from({ length: n }, (_, i) => as('owner', 'POST', `/api/workspaces/${t.ws}/elements`, { json: note(`${tag} ${i}`) })));
    // Checks are shared by the changes that arrive during one delivery: the revocation lands mid-burst.
    const before = burst(20, 'before');
    await new Promise((r) => setTimeout(r, 20));
    await vs.access.db.run('DELETE FROM api_tokens WHERE id = ?', [t.tokenId]);
    const after = await burst(5, 'after');
    await before;
    await endsWith(s, 'token_revoked', vs.access.streams.checkMs * 2 + 500);
    expect(after.every((r) => r.status === 201)).toBe(true);
    for (const r of after) expect(s.state.has(r.body.id)).toBe(false);
  });
});

describe('memberships through share links', () => {
  async function someone(): Promise<{ id: string; h: Record<string, string> }> {
    const name = `joiner${++seq}`;
    const u = await vs.access.users.create({ username: name, password: `${name} password` });
    return { id: u.id, h: { authorization: `Bearer ${(await vs.access.users.createToken(u.id, 'join')).token}` } };
  }
  const open = (token: string, u: { h: Record<string, string> }) => request('POST', '/api/share/open', { json: { token }, headers: u.h });
  const write = (ws: string, u: { h: Record<string, string> }) => request('POST', `/api/workspaces/${ws}/elements`, { json: note('member'), headers: u.h });

  it('revoking an edit link, or its expiry, ends the memberships made through it; direct grants stay', async () => {
    const ws = await freshWs();
    const members = async () => ((await as('owner', 'GET', `/api/workspaces/${ws}/members`)).body.members as { user: string; level: string; viaLink: string | null }[])
      .map((m) => `${m.user} ${m.level} ${m.viaLink ?? 'direct'}`).sort();
    const [a, b, c, d] = [await someone(), await someone(), await someone(), await someone()];
    const link = (await as('owner', 'POST', `/api/workspaces/${ws}/links`, { json: { scope: 'edit' } })).body;
    for (const u of [a, b]) expect((await open(link.token, u)).body.joined).toBe(true);
    // b is then made an editor by the owner: that membership no longer hangs on the link. d was a direct
    // viewer before opening the link: still a direct viewer.
    expect((await as('owner', 'PUT', `/api/workspaces/${ws}/members/${b.id}`, { json: { level: 'edit' } })).status).toBe(200);
    expect((await as('owner', 'PUT', `/api/workspaces/${ws}/members/${d.id}`, { json: { level: 'view' } })).status).toBe(200);
    expect((await open(link.token, d)).body.joined).toBe(false);
    expect(await members()).toEqual([`${a.id} edit ${link.id}`, `${b.id} edit direct`, `${d.id} view direct`].sort());
    expect((await write(ws, a)).status).toBe(201);
    const s = openStream(`/api/workspaces/${ws}/events`, a.h);
    await s.ready;

    expect((await as('owner', 'DELETE', `/api/workspaces/${ws}/links/${link.id}`)).status).toBe(200);
    expect((await write(ws, a)).status).toBe(404);
    expect((await request('GET', `/api/workspaces/${ws}`, { headers: a.h })).status).toBe(404);
    expect((await request('GET', '/api/workspaces', { headers: a.h })).body.workspaces).toEqual([]);
    expect((await write(ws, b)).status).toBe(201);
    expect((await write(ws, d)).status).toBe(403);
    expect(await members()).toEqual([`${b.id} edit direct`, `${d.id} view direct`].sort());
    await s.ended;
    expect(s.endedWith()?.code).toBe('access_removed');
    const removed = (await vs.access.db.all<{ event: string }>("SELECT event FROM changes WHERE workspace_id = ? AND event LIKE '%member.removed%'", [ws])).map((r) => r.event);
    expect(removed.map((e) => JSON.parse(e))).toEqual([{ type: 'member.removed', by: users.owner.id, user: a.id, reason: 'link_revoked' }]);

    // An expiring link: its members go when it expires (no one has to do anything), and can join again by a new link.
    const soon = (await as('owner', 'POST', `/api/workspaces/${ws}/links`, { json: { scope: 'edit', expiresInDays: 1 } })).body;
    expect((await open(soon.token, c)).body.joined).toBe(true);
    expect((await write(ws, c)).status).toBe(201);
    await vs.access.db.run('UPDATE share_links SET expires = ? WHERE id = ?', [Date.now() - 1, soon.id]);
    expect((await write(ws, c)).status).toBe(404);
    expect((await request('GET', '/api/workspaces', { headers: c.h })).body.workspaces).toEqual([]);
    expect(await members()).toEqual([`${b.id} edit direct`, `${d.id} view direct`].sort());
    const again = (await as('owner', 'POST', `/api/workspaces/${ws}/links`, { json: { scope: 'edit' } })).body;
    expect((await open(again.token, c)).body.joined).toBe(true);
    expect((await write(ws, c)).status).toBe(201);
  });

  it.skipIf(dbVariant() !== 'sqlite')('the migration to schema 4 tells direct members from link members in an older database', async () => {
    const { MIGRATIONS, openAccessDb } = await import('@vantage/access');
    const Database = (await import('better-sqlite3')).default;
    const file = path.join(tmp, 'schema3.sqlite');
    const old = new Database(file);
    const { migrationSql } = await import('@vantage/sql');
    for (const m of MIGRATIONS.slice(0, 3)) old.exec(migrationSql(m, 'sqlite'));
    old.pragma('user_version = 3');
    const t = new Date().toISOString();
    for (const u of ['uo', 'ux', 'uy', 'uz']) old.prepare("INSERT INTO users VALUES (?, ?, ?, 'x', 'user', 0, ?, ?)").run(u, u, u, t, t);
    old.prepare("INSERT INTO workspaces (id, owner_id, name, created, updated) VALUES ('w1', 'uo', 'old', ?, ?)").run(t, t);
    old.prepare("INSERT INTO share_links (id, workspace_id, token_hash, scope, created_by, created, revoked) VALUES ('l1', 'w1', 'h1', 'edit', 'uo', ?, 0), ('l2', 'w1', 'h2', 'edit', 'uo', ?, 1)").run(t, t);
    const ev = old.prepare("INSERT INTO changes (workspace_id, event, created) VALUES ('w1', ?, 0)");
    const mem = old.prepare("INSERT INTO workspace_members VALUES ('w1', ?, ?, ?, ?)");
    // ux joined by l1; uy joined by l1 and was then set by the owner (direct); uz joined by l2, revoked since.
    mem.run('ux', 'edit', 'l1', t); ev.run(JSON.stringify({ type: 'member.joined', by: 'ux', user: 'ux' }));
    mem.run('uy', 'view', 'l1', t); ev.run(JSON.stringify({ type: 'member.joined', by: 'uy', user: 'uy' })); ev.run(JSON.stringify({ type: 'member.set', by: 'uo', user: 'uy', level: 'view' }));
    mem.run('uz', 'edit', 'l2', t); ev.run(JSON.stringify({ type: 'member.joined', by: 'uz', user: 'uz' }));
    old.close();
    const db = await openAccessDb(file);
    try {
      expect((await db.get<{ user_version: number }>('PRAGMA user_version'))!.user_version).toBe(MIGRATIONS.length);
      expect(await db.all('SELECT user_id, via_link FROM workspace_members ORDER BY user_id')).toEqual([{ user_id: 'ux', via_link: 'l1' }, { user_id: 'uy', via_link: null }]);
      // The feed goes on after the old file's last change (step 6 took its end from the table).
      expect((await db.get<{ value: number }>("SELECT value FROM counters WHERE name = 'changes'"))!.value).toBe(4);
    } finally {
      await db.close();
    }
  });
});

describe('bad input', () => {
  it('oversized bodies, wrong types, injection strings and unicode: clear 4xx, nothing stored', async () => {
    const count = async () => Number((await vs.access.db.get<{ n: number }>('SELECT (SELECT count(*) FROM workspaces) + (SELECT count(*) FROM elements) + (SELECT count(*) FROM users) AS n'))!.n);
    const before = await count();
    const big = await as('owner', 'POST', `/api/workspaces/${W}/elements`, { json: { kind: 'annotation', data: { title: 'x', text: 'y'.repeat(300_000), target: { type: 'point', position: [0, 0, 0] } } } });
    expect(big.status).toBe(413);
    expect(big.body.error.code).toBe('payload_too_large');
    const cases: [string, string, unknown, number][] = [
      ['POST', '/api/workspaces', { name: 42 }, 400],
      ['POST', '/api/workspaces', { name: 'ok', datasets: ["demo'; DROP TABLE users; --"] }, 400],
      ['POST', '/api/workspaces', { name: 'ok', extra: true }, 400],
      ['POST', `/api/workspaces/${W}/elements`, { kind: 'annotation', data: { title: 'x', target: { type: 'point', position: [0, 'NaN', 0] } } }, 400],
      ['POST', `/api/workspaces/${W}/elements`, { kind: 'measurement', data: { type: 'distance', points: [[0, 0, 0]] } }, 400],
      ['POST', `/api/workspaces/${W}/elements`, { kind: 'bogus', data: {} }, 400],
      ['PUT', `/api/workspaces/${W}/elements/${'e../../etc'}`, { version: 1, data: {} }, 404],
      ['PUT', `/api/workspaces/${W}/elements/${encodeURIComponent('e../../etc')}`, { version: 1, data: {} }, 400],
      ['GET', `/api/workspaces/${encodeURIComponent("w' OR '1'='1")}`, undefined, 400],
      ['GET', '/api/datasets/..%2f..%2fcatalog.sqlite', undefined, 400],
      ['POST', '/api/users', { username: 'bob\u0000', password: 'long enough password' }, 400],
      ['POST', '/api/tokens', { name: 'x\u0007bell' }, 400],
    ];
    for (const [m, p, json, status] of cases) {
      const r = await as('admin', m, p, json === undefined ? {} : { json });
      expect(r.status, `${m} ${p}: ${r.text}`).toBe(status);
      expect(r.body?.error?.code, r.text).toMatch(/^[a-z_]+$/);
      expect(r.text).not.toMatch(/SQLITE|\n\s+at /);
    }
    const bad = await request('POST', `/api/workspaces/${W}/elements`, { raw: '{"kind": "annotation", ', headers: { ...headersOf('owner'), 'content-type': 'application/json' } });
    expect(bad.status).toBe(400);
    expect((await request('POST', `/api/workspaces/${W}/elements`, { raw: 'kind=annotation', headers: { ...headersOf('owner'), 'content-type': 'application/x-www-form-urlencoded' } })).status).toBe(415);
    expect(await count()).toBe(before);
    // Malformed or forged credentials count as none.
    const forged: Record<string, string>[] = [{ cookie: 'vantage_session=%E0%A4%A' }, { cookie: 'vantage_session=vs_forged' }, { authorization: 'Bearer vt_forged' }, { 'x-vantage-share': 'vl_forged' }];
    for (const h of forged) {
      const me = await request('GET', '/api/auth/me', { headers: h });
      expect(me.status).toBe(200);
      expect(me.body).toMatchObject({ user: null, link: null });
      expect((await request('GET', `/api/datasets/${DS}/v/${demoVersion}/nodes/r`, { headers: h })).status).toBe(404);
    }
    // Unicode is data, kept as given.
    const u = await as('owner', 'POST', '/api/workspaces', { json: { name: 'Messkampagne Zürich 測量 🚁', description: 'ÆØÅ – “quotes” – עברית' } });
    expect(u.status).toBe(201);
    expect((await as('owner', 'GET', `/api/workspaces/${u.body.id}`)).body.name).toBe('Messkampagne Zürich 測量 🚁');
  });

  it('accepts only UTF-8 JSON: other charsets and UTF-16/32 bodies get 415 unsupported_media_type', async () => {
    const count = async () => Number((await vs.access.db.get<{ n: number }>('SELECT count(*) AS n FROM workspaces'))!.n);
    const before = await count();
    const text = JSON.stringify({ name: 'encoded' });
    const le16 = Buffer.from(text, 'utf16le');
    const be16 = Buffer.from(le16).swap16();
    const le32 = Buffer.alloc(text.length * 4);
    for (let i = 0; i < text.length; i++) le32.writeUInt32LE(text.charCodeAt(i), i * 4);
    const bom = (...b: number[]) => Buffer.from(b);
    const refused: [Buffer, string][] = [
      [le16, 'application/json; charset=utf-16le'],
      [be16, 'application/json; charset=UTF-16BE'],
      [Buffer.concat([bom(0xfe, 0xff), be16]), 'application/json; charset=utf-16'],
      [Buffer.concat([bom(0xff, 0xfe), le16]), 'application/json'],
      [Buffer.concat([bom(0xfe, 0xff), be16]), 'application/json'],
      [Buffer.concat([bom(0xff, 0xfe, 0, 0), le32]), 'application/json'],
      [le16, 'application/json'], // UTF-16 without a BOM: NUL bytes never occur in UTF-8 JSON
      [Buffer.from(text), 'application/json; charset=iso-8859-1'],
    ];
    for (const [raw, type] of refused) {
      const r = await request('POST', '/api/workspaces', { raw, headers: { ...headersOf('owner'), 'content-type': type } });
      expect(r.status, `${type} ${raw.subarray(0, 4).toString('hex')}: ${r.text}`).toBe(415);
      expect(r.body.error.code).toBe('unsupported_media_type');
      expect(r.body.error.message).toMatch(/UTF-8/);
    }
    // Bytes that are not UTF-8 at all are a bad request, not silently replaced characters.
    const broken = Buffer.concat([Buffer.from('{"name": "bad '), bom(0xc3, 0x28), Buffer.from('"}')]);
    const b = await request('POST', '/api/workspaces', { raw: broken, headers: { ...headersOf('owner'), 'content-type': 'application/json' } });
    expect(b.status, b.text).toBe(400);
    expect(b.body.error.code).toBe('bad_request');
    expect(await count()).toBe(before);
    for (const type of ['application/json', 'application/json; charset=utf-8', 'application/json; charset="UTF-8"']) {
      const ok = await request('POST', '/api/workspaces', { raw: Buffer.from(JSON.stringify({ name: 'Zürich 測量' })), headers: { ...headersOf('owner'), 'content-type': type } });
      expect(ok.status, `${type}: ${ok.text}`).toBe(201);
      expect(ok.body.name).toBe('Zürich 測量');
    }
  });

  it('sends security headers and no CORS grant', async () => {
    const r = await request('GET', '/api/auth/me', { headers: { origin: 'https://evil.example' } });
    expect(r.headers['x-content-type-options']).toBe('nosniff');
    expect(r.headers['x-frame-options']).toBe('DENY');
    expect(r.headers['content-security-policy']).toContain("default-src 'self'");
    expect(r.headers['access-control-allow-origin']).toBeUndefined();
    // An open change stream too (the other classes of response: tests/api.test.ts).
    const sse = await as('owner', 'GET', `/api/workspaces/${W}/events`);
    expect(sse.headers['content-type']).toMatch(/^text\/event-stream/);
    expect(sse.headers['x-frame-options']).toBe('DENY');
    expect(sse.headers['referrer-policy']).toBe('no-referrer');
    expect(sse.headers['content-security-policy']).toContain("frame-ancestors 'none'");
  });

  it('serves an OpenAPI 3.1 document generated from the same schemas', async () => {
    const r = await request('GET', '/api/openapi.json');
    expect(r.body.openapi).toBe('3.1.0');
    const post = r.body.paths['/api/workspaces/{id}/elements'].post;
    expect(post.requestBody.content['application/json'].schema.properties.kind.enum).toEqual(['annotation', 'measurement', 'selection', 'view']);
    expect(r.body.paths['/api/workspaces/{id}'].get.parameters[0]).toMatchObject({ name: 'id', in: 'path', required: true });
    expect(r.body.paths['/api/datasets/{id}/hierarchy'].get.parameters.map((p: { name: string }) => p.name)).toEqual(['id', 'root', 'depth']);
    for (const key of Object.keys(MATRIX).filter((k) => k.includes(' /api/'))) {
      const [m, p] = key.split(' ');
      expect(r.body.paths[p.replace(/:([a-z]+)/gi, '{$1}')]?.[m], key).toBeDefined();
    }
  });
});

describe('durability', () => {
  it('a restart keeps users, rights, workspaces and elements; a killed writer loses nothing acknowledged', async () => {
    const before = (await as('owner', 'GET', `/api/workspaces/${W}`)).body;
    // A child process writes elements and prints each acknowledged id; it is SIGKILLed mid-stream.
    const child = (await import('node:child_process')).spawn(process.execPath, ['--import', 'tsx', path.join(REPO_ROOT, 'tests/fixtures/access-writer.ts'), accessDb ?? path.join(storeDir, 'access.sqlite'), W, users.owner.id], { stdio: ['ignore', 'pipe', 'inherit'], cwd: REPO_ROOT });
    const acked: string[] = [];
    await new Promise<void>((resolve) => {
      child.stdout!.on('data', (d: Buffer) => {
        for (const line of d.toString().split('\n').filter(Boolean)) acked.push(line.trim());
        if (acked.length >= 30 && !child.killed) { child.kill('SIGKILL'); }
      });
      child.once('exit', () => resolve());
    });
    expect(acked.length).toBeGreaterThanOrEqual(30);
    await srv.close();
    vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [plansDir], pipelineThreads: 2, accessDb });
    srv = await vs.listen(0, '127.0.0.1');
    const after = (await as('owner', 'GET', `/api/workspaces/${W}`)).body;
    const ids = new Set(after.elements.map((e: { id: string }) => e.id));
    for (const e of before.elements) expect(ids.has(e.id)).toBe(true);
    for (const id of acked) expect(ids.has(id), `acknowledged ${id}`).toBe(true);
    expect((await as('viewer', 'GET', `/api/datasets/${DS}`)).status).toBe(200);
    expect((await as('stranger', 'GET', `/api/datasets/${DS}`)).status).toBe(404);
    if (dbVariant() === 'sqlite') expect((await vs.access.db.get<{ journal_mode: string }>('PRAGMA journal_mode'))!.journal_mode).toBe('wal');
  }, 60_000);
});

/** A client of a workspace event stream that applies the events to its own copy of the elements. */
function openStream(p: string, headers: Record<string, string>) {
  const state = new Map<string, { version: number; data: unknown }>();
  const seen: string[] = [];
  const seqs: number[] = [];
  let buf = '', resolveReady!: () => void, resolveEnded!: () => void, last = -1;
  let endedWith: { code: string; message: string } | null = null;
  const ready = new Promise<void>((r) => { resolveReady = r; });
  /** Resolves when the server ends the response. */
  const ended = new Promise<void>((r) => { resolveEnded = r; });
  const waiters: (() => void)[] = [];
  const req = http.request({ host: '127.0.0.1', port: srv.port, path: p, method: 'GET', headers, agent: false }, (res) => {
    res.setEncoding('utf8');
    res.on('end', () => resolveEnded());
    res.on('data', (d: string) => {
      resolveReady();
      buf += d;
      let i: number;
      while ((i = buf.indexOf('\n\n')) >= 0) {
        const block = buf.slice(0, i); buf = buf.slice(i + 2);
        const idLine = block.split('\n').find((l) => l.startsWith('id: '));
        if (idLine) { last = Number(idLine.slice(4)); seqs.push(last); }
        const data = block.split('\n').find((l) => l.startsWith('data: '));
        if (!data) continue;
        const ev = JSON.parse(data.slice(6));
        seen.push(ev.type);
        if (ev.type === 'access.ended') endedWith = { code: ev.code, message: ev.message };
        if (ev.type === 'element.created' || ev.type === 'element.updated') {
          const old = state.get(ev.element.id);
          if (!old || old.version < ev.element.version) state.set(ev.element.id, { version: ev.element.version, data: ev.element.data });
        } else if (ev.type === 'element.deleted') state.delete(ev.element.id);
      }
      for (const w of waiters.splice(0)) w();
    });
  });
  req.on('error', () => {});
  req.end();
  return {
    ready, state, seen, seqs, ended,
    endedWith: () => endedWith,
    lastId: () => last,
    until(pred: (s: typeof state) => boolean, ms: number): Promise<void> {
      return new Promise((resolve, reject) => {
        const t = setTimeout(() => reject(new Error(`stream did not converge: ${state.size} elements`)), ms);
        const check = () => { if (pred(state)) { clearTimeout(t); resolve(); } else waiters.push(check); };
        check();
      });
    },
    close: () => req.destroy(),
  };
}
