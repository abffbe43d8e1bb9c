/**
 * 3D Tiles 1.1 of a dataset (@vantage/export's Tiles3dExport): `tileset.json` (revalidated: it names the
 * current version) and one GLB per LOD node under a versioned URL, immutable like node payloads, with the
 * same rights (a dataset the caller may not view is a 404; non-public ones are private to the browser cache).
 *
 * The URL's version is the dataset version plus a fingerprint of its layers (`<version>-l<hex>`): layers
 * change without a new dataset version and their columns are in the tiles, so a layer added or replaced
 * gives new URLs instead of changing an immutable answer.
 *
 * Generated GLBs are cached in memory, LRU by a byte budget (TileRouterOptions.tiles3dCacheBytes, default
 * 64 MiB): generating one is decoding a node payload plus a few ms of encoding, so a disk cache is not worth
 * its clean-up. The open exports (file handles, the tree's boxes) are kept per dataset for their version.
 *
 * GLBs go out brotli- (quality 5) or gzip-encoded (level 6) when the client takes it, cached in that form:
 * meshopt's output is made to be compressed further (measured with meshopt codec v1: 7.6 → 7.0 B/pt on the 2 M
 * demo scene, 6.3 → 4.6 on las_with_several_extra_byte_bloc.laz; with codec v0 8.5 → 7.5 and 7.9 → 5.7; both codings
 * within 1 %; brotli 5 costs ~0.3 ms per 1000 points,
 * quality 9 another 1 % for 10× the time).
 *
 * A workspace's tileset (`/api/workspaces/:id/3dtiles/tileset.json`, the workspace's view right) has the
 * datasets of the workspace the caller may view as external tilesets, by relative URLs.
 */
import { createHash } from 'node:crypto';
import type { IncomingMessage } from 'node:http';
import { promisify } from 'node:util';
import zlib from 'node:zlib';
import { z } from 'zod';
import { HttpError, ResourceId, route, type AnyRoute } from '@vantage/access/http';
import { Tiles3dExport, workspaceTileset, type WorkspaceItem } from '@vantage/export';
import { IMMUTABLE, REVALIDATE, type TileContext } from '../context.ts';
import type { VersionEntry } from '../catalog-cache.ts';
import { ByteLru, cachedImmutable, chooseCoding, type Coding } from '../http.ts';
import { DatasetParams, NodeParams, described } from '../schemas.ts';

interface Open { token: string; ex: Promise<Tiles3dExport> }

const brotli = promisify(zlib.brotliCompress), gzip = promisify(zlib.gzip);
async function encode(g: Buffer, coding: Coding): Promise<Buffer> {
  if (coding === 'br') return brotli(g, { params: { [zlib.constants.BROTLI_PARAM_QUALITY]: 5, [zlib.constants.BROTLI_PARAM_SIZE_HINT]: g.length } });
  if (coding === 'gzip') return gzip(g, { level: 6 });
  return g;
}
const WorkspaceParams = z.object({ id: ResourceId });

/** The version token of a dataset's tiles: its version, plus its layers' names and versions when it has any. */
function tokenOf(e: VersionEntry): string {
  const layers = e.layers();
  if (!layers.length) return e.version;
  const h = createHash('sha256').update(JSON.stringify(layers.map((l) => [l.name, l.version]))).digest('hex').slice(0, 12);
  return `${e.version}-l${h}`;
}

export function tiles3dRoutes(t: TileContext, cacheBytes = 64 * 2 ** 20): AnyRoute[] {
  const glbs = new ByteLru<Buffer>(cacheBytes);
  const open = new Map<string, Open>();

  const exportOf = (id: string, e: VersionEntry): Open => {
    const token = tokenOf(e);
    const o = open.get(id);
    if (o?.token === token) return o;
    if (o) {
      // An older version: requests still generating from it finish first (its files stay readable).
      setTimeout(() => void o.ex.then((x) => x.close(), () => undefined), 60_000).unref();
      glbs.dropPrefix(`${o.token}/`);
    }
    // Cluster mode: the version's files downloaded to this host first (t.local); nothing on the embedded store.
    const opened = () => Tiles3dExport.open(t.store, id, { meta: e.meta, layers: e.layers() });
    const local = t.local(e);
    const n: Open = { token, ex: local ? local.then(opened) : opened() };
    n.ex.catch(() => open.delete(id));
    open.set(id, n);
    return n;
  };
  const entry = (id: string, req: IncomingMessage): Promise<VersionEntry> => t.dataset(id, req);

  return [
    route({
      method: 'get', path: '/api/datasets/:id/3dtiles/tileset.json',
      summary: 'The dataset as a 3D Tiles 1.1 tileset (explicit tree, refine ADD, ENU frame at the dataset centre placed in ECEF; a local frame without CRS); tiles under versioned URLs',
      tags: ['tiles'], auth: 'public', params: DatasetParams,
      responses: { 200: described('tileset.json'), 304: described('not modified'), 404: described('no such dataset, or not visible to the caller') },
      async handler({ req, res, params: { id } }) {
        const e = await entry(id, req);
        const o = exportOf(id, e);
        if (cachedImmutable(req, res, `"3dt-${o.token}"`, t.scoped(id, REVALIDATE, req))) return;
        const ex = await o.ex;
        if (!ex.contentKeys().length) throw new HttpError(404, 'node_not_found', `dataset "${id}" has no points to tile`);
        // Relative to this URL: ../v/<token>/3dtiles/tiles/<key>.glb (works behind any path prefix).
        const body = JSON.stringify(ex.tileset((k) => `../v/${o.token}/3dtiles/tiles/${k}.glb`));
        res.statusCode = 200;
        res.setHeader('Content-Type', 'application/json');
        res.end(body);
      },
    }),
    route({
      method: 'get', path: '/api/datasets/:id/v/:version/3dtiles/tiles/:key.glb',
      summary: 'One LOD node as a glTF 2.0 point tile (16-bit POSITION, KHR_mesh_quantization + KHR_meshopt_compression; COLOR_0; EXT_structural_metadata properties; EXT_mesh_features point IDs); immutable, brotli/gzip when accepted',
      tags: ['tiles'], auth: 'public', params: NodeParams,
      responses: {
        200: described('the GLB (model/gltf-binary)'), 304: described('not modified'),
        404: described('no such dataset or tile, or not visible to the caller; stale_version: not the current version (error.current)'),
      },
      async handler({ req, res, params: p }) {
        const e = await entry(p.id, req);
        const o = exportOf(p.id, e);
        if (p.version !== o.token) throw new HttpError(404, 'stale_version', `version ${p.version} of dataset "${p.id}"'s 3D tiles is not the current one; reload tileset.json`, { current: o.token });
        const ex = await o.ex;
        if (!ex.hasContent(p.key)) throw new HttpError(404, 'node_not_found', `dataset "${p.id}" has no tile ${p.key}`);
        if (cachedImmutable(req, res, `"${o.token}-${p.key}"`, t.scoped(p.id, IMMUTABLE, req))) return;
        const coding = chooseCoding(req.headers['accept-encoding']);
        const ck = `${o.token}/${p.key}/${coding}`;
        let g = glbs.get(ck);
        if (!g) {
          g = await encode(await ex.glb(p.key), coding);
          glbs.set(ck, g);
        }
        res.statusCode = 200;
        res.setHeader('Content-Type', 'model/gltf-binary');
        if (coding !== 'identity') res.setHeader('Content-Encoding', coding);
        res.setHeader('Content-Length', g.length);
        res.end(g);
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/3dtiles/tileset.json',
      summary: 'A workspace as a 3D Tiles 1.1 tileset: each dataset of the workspace the caller may view is a child tile whose content is the dataset\'s tileset.json (relative URL); the workspace\'s view right',
      tags: ['tiles'], auth: 'public', params: WorkspaceParams,
      responses: { 200: described('tileset.json'), 304: described('not modified'), 404: described('no such workspace, or not visible to the caller') },
      async handler({ req, res, params: { id } }) {
        if (!t.access?.workspaceDatasets) throw new HttpError(404, 'not_found', `no workspace ${id}`);
        const items: WorkspaceItem[] = [];
        for (const ds of await t.access.workspaceDatasets(req, id)) {
          // Datasets the caller may not view (or no longer in the store, or without points) are left out.
          const e = t.catalog.get(ds);
          if (!e || !(await t.checkView(req, ds))) continue;
          const ex = await exportOf(ds, e).ex;
          if (!ex.contentKeys().length) continue;
          // Relative to /api/workspaces/<id>/3dtiles/tileset.json.
          items.push({ id: ds, tileset: ex.tileset(), uri: `../../../datasets/${encodeURIComponent(ds)}/3dtiles/tileset.json` });
        }
        const body = JSON.stringify(workspaceTileset(id, items));
        // What the caller sees depends on its rights: private, revalidated, by a hash of the answer.
        const etag = `"3dtw-${createHash('sha256').update(body).digest('hex').slice(0, 20)}"`;
        if (cachedImmutable(req, res, etag, 'private, no-cache')) return;
        res.statusCode = 200;
        res.setHeader('Content-Type', 'application/json');
        res.end(body);
      },
    }),
  ];
}
