/**
 * The routes of /api/uploads, in the server's route table form (so they are in the OpenAPI document and
 * the authorization matrix): tus creation (POST) and transfer (PATCH; HEAD, which express routes to the GET
 * route of the same path) handed to @tus/server after the checks, and the status API.
 */
import express, { type NextFunction, type Request, type Response, type Router } from 'express';
import { z } from 'zod';
import { ApiRoutes, HttpError, route, sendHttpError, type AccessControl, type RouteDef } from '@vantage/access';
import { UPLOAD_STATUSES, type UploadRow } from './db.ts';
import { UPLOAD_ID_RE, type Uploads } from './service.ts';

const Params = z.object({ id: z.string().regex(UPLOAD_ID_RE, 'an upload id (32 hexadecimal digits)') }).strict();
const Err = (description: string) => ({ description });

export const UploadOut = z.object({
  id: z.string(),
  url: z.string(),
  filename: z.string(),
  size: z.number(),
  offset: z.number(),
  status: z.enum(UPLOAD_STATUSES),
  stage: z.string().optional(),
  pointsDone: z.number().optional(),
  pointsTotal: z.number().optional(),
  pointsPerSecond: z.number().optional(),
  etaSeconds: z.number().optional(),
  dataset: z.string().optional(),
  error: z.object({ code: z.string(), message: z.string() }).optional(),
  name: z.string().optional(),
  crs: z.string().optional(),
  workspace: z.string().optional(),
  warnings: z.array(z.string()),
  user: z.string(),
  createdAt: z.string(),
  updatedAt: z.string(),
});
export type UploadView = z.infer<typeof UploadOut>;

/** An upload as the status API shows it (`offset`: Uploads.offsetOf): fields without a value are left out. */
export function uploadView(r: UploadRow, offset: number): UploadView {
  const opt = <K extends string, V>(k: K, v: V | null): { [P in K]?: V } => (v === null || v === undefined ? {} : { [k]: v }) as { [P in K]?: V };
  return {
    id: r.id, url: `/api/uploads/${r.id}`, filename: r.filename, size: r.size, offset, status: r.status,
    ...opt('stage', r.stage), ...opt('pointsDone', r.pointsDone), ...opt('pointsTotal', r.pointsTotal),
    ...opt('pointsPerSecond', r.pointsPerSecond), ...opt('etaSeconds', r.etaSeconds),
    // The dataset id is shown once it is published (before, it is only reserved).
    ...(r.status === 'published' ? opt('dataset', r.dataset) : {}),
    ...(r.errorCode ? { error: { code: r.errorCode, message: r.errorMessage ?? '' } } : {}),
    ...opt('name', r.name), ...opt('crs', r.crs), ...opt('workspace', r.workspace),
    warnings: r.warnings, user: r.userId, createdAt: r.created, updatedAt: r.updated,
  };
}

export function uploadRoutes(u: Uploads): RouteDef[] {
  const view = async (r: UploadRow): Promise<UploadView> => uploadView(r, await u.offsetOf(r));
  const table = new ApiRoutes().add(
    route({
      method: 'post', path: '/api/uploads', summary: 'Start a resumable upload of a LAS/LAZ file (tus 1.0.0 creation; Upload-Length, Upload-Metadata: filename, name, crs, sha256, workspace)', tags: ['uploads'], auth: 'user',
      responses: {
        201: { description: 'created: Location /api/uploads/{id}; send the bytes with PATCH' }, 400: Err('bad Upload-Length or Upload-Metadata'),
        401: Err('not logged in'), 412: Err('no Tus-Resumable header'), 413: Err('larger than the server takes, or over the user\'s quota'),
      },
      async handler({ req, res, principal }) {
        await u.create(req, res, principal);
        return undefined;
      },
    }),
    route({
      method: 'patch', path: '/api/uploads/:id', summary: 'Send bytes of an upload at Upload-Offset (tus 1.0.0; application/offset+octet-stream); HEAD gives the offset to resume at', tags: ['uploads'], auth: 'user',
      params: Params,
      responses: {
        204: { description: 'received: Upload-Offset is the new offset' }, 404: Err('no such upload of the caller'), 409: Err('wrong offset, or the upload takes no more bytes'),
        413: Err('over the user\'s quota'),
      },
      async handler({ req, res, principal, params }) {
        await u.transfer(req, res, principal, params.id);
        return undefined;
      },
    }),
    route({
      method: 'get', path: '/api/uploads', summary: 'My uploads (newest first) with their verification and ingest state', tags: ['uploads'], auth: 'user',
      responses: { 200: { description: 'the uploads', schema: z.object({ uploads: z.array(UploadOut) }) } },
      handler: async ({ principal }) => ({ uploads: await Promise.all((await u.db.list(principal.user!.id)).map(view)) }),
    }),
    route({
      method: 'get', path: '/api/uploads/:id', summary: 'One upload: bytes received, status, ingest stage and progress (points/s, ETA), the dataset once published, the error. HEAD (tus): Upload-Offset and Upload-Length, where to resume', tags: ['uploads'], auth: 'user',
      params: Params, responses: { 200: { description: 'the upload', schema: UploadOut }, 404: Err('no such upload of the caller') },
      async handler({ req, res, principal, params }) {
        if (req.method === 'HEAD') {
          await u.transfer(req, res, principal, params.id);
          return undefined;
        }
        return view(await u.visible(principal, params.id));
      },
    }),
    route({
      method: 'delete', path: '/api/uploads/:id', summary: 'Cancel an upload that has not ended (uploading, verifying, queued or ingesting): its bytes are removed, nothing is published (tus termination)', tags: ['uploads'], auth: 'user',
      params: Params,
      responses: { 200: { description: 'cancelled (204 for tus clients, who send Tus-Resumable)', schema: UploadOut }, 404: Err('no such upload of the caller'), 409: Err('the upload has ended already') },
      async handler({ req, res, principal, params }) {
        const row = await u.visible(principal, params.id);
        if (!await u.queue.cancel(row.id)) throw new HttpError(409, 'conflict', `upload ${row.id} (${row.filename}) has ended (${row.status}): nothing to cancel`);
        if (req.headers['tus-resumable']) {
          res.status(204).setHeader('Tus-Resumable', '1.0.0');
          res.end();
          return undefined;
        }
        return view((await u.db.get(row.id))!);
      },
    }),
  );
  return table.routes;
}

/** The express router of /api/uploads: the route table, its errors as JSON. */
export function uploadsRouter(access: AccessControl, routes: RouteDef[]): Router {
  const r = express.Router();
  new ApiRoutes().add(...routes).router((req) => access.principal(req), r);
  r.use('/api/uploads', (err: unknown, _req: Request, res: Response, next: NextFunction) => {
    if (err instanceof HttpError) return sendHttpError(res, err);
    next(err);
  });
  return r;
}
