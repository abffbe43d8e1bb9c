/** Dataset rights: owner, public flag and per-user grants, managed by the dataset's admins. */
import { z } from 'zod';
import { HttpError } from '../errors.ts';
import { route, type AnyRoute } from '../routes.ts';
import { DatasetId, Id } from '../schemas.ts';
import { Err, type ApiDeps } from './shared.ts';

const AclOut = z.object({
  dataset: z.string(), owner: z.string().nullable(), ownerName: z.string().nullable(), public: z.boolean(),
  grants: z.array(z.object({ user: z.string(), username: z.string().nullable(), level: z.string() })),
});
const DsParams = z.object({ id: DatasetId }).strict();

export function datasetRightsRoutes(d: ApiDeps): AnyRoute[] {
  const { datasets, needDatasetAdmin } = d;
  return [
    route({
      method: 'get', path: '/api/datasets/:id/access', summary: 'Owner, public flag and grants of a dataset (its admins)', tags: ['datasets'], auth: 'user',
      params: DsParams, responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset (or not visible)') },
      async handler({ principal, params }) {
        await needDatasetAdmin(principal, params.id);
        return datasets.acl(params.id);
      },
    }),
    route({
      method: 'patch', path: '/api/datasets/:id/access', summary: 'Make a dataset public or private; change its owner (administrators)', tags: ['datasets'], auth: 'user',
      params: DsParams, body: z.object({ public: z.boolean().optional(), owner: Id.nullable().optional() }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 403: Err('not allowed'), 404: Err('no such dataset') },
      async handler({ principal, params, body }) {
        await needDatasetAdmin(principal, params.id);
        if (body.owner !== undefined && principal.user!.role !== 'admin') throw new HttpError(403, 'forbidden', 'only an administrator may change the owner of a dataset');
        const r = await datasets.set(params.id, body);
        return r;
      },
    }),
    route({
      method: 'put', path: '/api/datasets/:id/grants/:user', summary: 'Give a user view, edit or admin rights on a dataset', tags: ['datasets'], auth: 'user',
      params: z.object({ id: DatasetId, user: Id }).strict(), body: z.object({ level: z.enum(['view', 'edit', 'admin']) }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset or user') },
      async handler({ principal, params, body }) {
        await needDatasetAdmin(principal, params.id);
        return datasets.grant(params.id, params.user, body.level, principal.user!.id);
      },
    }),
    route({
      method: 'delete', path: '/api/datasets/:id/grants/:user', summary: 'Take a user\'s grant on a dataset away', tags: ['datasets'], auth: 'user',
      params: z.object({ id: DatasetId, user: Id }).strict(),
      responses: { 200: { description: 'rights', schema: AclOut }, 404: Err('no such dataset') },
      async handler({ principal, params }) {
        await needDatasetAdmin(principal, params.id);
        return datasets.revoke(params.id, params.user);
      },
    }),
  ];
}
