/** GeoJSON / KML files uploaded to a workspace, drawn as its context layers (see the render configuration's `contextLayers`). */
import { z } from 'zod';
import { CONTEXT_FILE_TYPES, kindOfType } from '../context/files.ts';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { Id, Name } from '../schemas.ts';
import { Err, WsParams, type ApiDeps } from './shared.ts';

const FileOut = z.object({
  id: z.string(), name: z.string(), kind: z.enum(['geojson', 'kml']), bytes: z.number(), features: z.number(), url: z.string(), createdAt: z.string(),
});
const FileParams = z.object({ id: Id, file: Id }).strict();

export function contextFileRoutes(d: ApiDeps): AnyRoute[] {
  const { ac, changed } = d;
  const files = ac.contextFiles;
  const limit = files.limits.fileBytes;
  return [
    route({
      method: 'get', path: '/api/workspaces/:id/context-files', summary: 'The GeoJSON / KML files uploaded to a workspace', tags: ['context'], auth: 'public',
      params: WsParams,
      responses: { 200: { description: 'the files, oldest first', schema: z.object({ files: z.array(FileOut) }) } },
      handler: async ({ principal, params }) => ({ files: await files.list(principal, params.id) }),
    }),
    route({
      method: 'post', path: '/api/workspaces/:id/context-files', summary: 'Upload a GeoJSON or KML file as the body (editors); it is checked first', tags: ['context'], auth: 'public',
      params: WsParams, query: z.object({ name: Name }).strict(),
      raw: { types: [...CONTEXT_FILE_TYPES.geojson, ...CONTEXT_FILE_TYPES.kml], limit, description: 'the file: GeoJSON (RFC 7946, WGS 84) or KML, UTF-8' },
      responses: {
        201: { description: 'stored', schema: FileOut },
        400: Err('not a valid GeoJSON / KML file: the message names the first problem'),
        413: Err('larger than the limit (20 MiB by default), or the workspace\'s files would pass theirs'),
        415: Err('not one of the media types'),
      },
      async handler({ req, principal, params, query, raw, status }) {
        // Rights before reading: a refused upload is not read.
        await ac.workspaces.require(principal, params.id, 'edit');
        const data = await raw();
        const kind = kindOfType(req.headers['content-type']);
        if (!kind) throw new HttpError(415, 'unsupported_media_type', 'send GeoJSON or KML');
        const out = await files.add(principal, params.id, { name: query.name, kind, data });
        status(201);
        await changed();
        return out;
      },
    }),
    route({
      method: 'get', path: '/api/workspaces/:id/context-files/:file', summary: 'An uploaded GeoJSON / KML file', tags: ['context'], auth: 'public',
      params: FileParams,
      responses: { 200: { description: 'the file as uploaded (application/geo+json or application/vnd.google-earth.kml+xml)' }, 404: Err('no such file in this workspace') },
      async handler({ req, res, principal, params }) {
        const f = await files.get(principal, params.id, params.file);
        const etag = `"${f.id}"`;
        // Private: the rights may change, so a cache asks again each time (an unchanged file is a 304).
        res.setHeader('Cache-Control', 'private, no-cache');
        res.setHeader('ETag', etag);
        if (req.headers['if-none-match'] === etag) { res.status(304).end(); return undefined; }
        res.setHeader('Content-Type', `${CONTEXT_FILE_TYPES[f.kind][0]}${f.kind === 'geojson' ? '' : '; charset=utf-8'}`);
        // A user's file opened in a tab must not run as a page of this origin (an XHTML island in a KML).
        res.setHeader('X-Content-Type-Options', 'nosniff');
        res.setHeader('Content-Security-Policy', "sandbox; default-src 'none'");
        res.setHeader('Content-Disposition', `attachment; filename="${f.name.replace(/[^A-Za-z0-9._ -]/g, '_').slice(0, 100)}.${f.kind}"`);
        res.status(200).end(f.data);
        return undefined;
      },
    }),
    route({
      method: 'delete', path: '/api/workspaces/:id/context-files/:file', summary: 'Delete an uploaded file (editors) and the context layers that draw it', tags: ['context'], auth: 'public',
      params: FileParams,
      responses: { 200: { description: 'deleted; `layersRemoved`: layers of the render configuration that drew it', schema: z.object({ ok: z.literal(true), layersRemoved: z.number() }) } },
      async handler({ principal, params }) {
        const out = await files.delete(principal, params.id, params.file);
        await changed();
        return { ok: true as const, ...out };
      },
    }),
  ];
}
