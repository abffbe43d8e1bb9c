/** The API's own description: the OpenAPI 3.1 document of this table and the tables it is given (the tile API). */
import type { ApiRoutes, AnyRoute, RouteDef } from '../routes.ts';
import { route } from '../routes.ts';

export function metaRoutes(api: ApiRoutes, documented: () => readonly RouteDef[] | undefined): AnyRoute[] {
  return [
    route({
      method: 'get', path: '/api/openapi.json', summary: 'This document', tags: ['meta'], auth: 'public',
      responses: { 200: { description: 'OpenAPI 3.1' } },
      handler: () => api.openapi({
        title: 'Vantage API', version: '1',
        description: 'Tiles, users, dataset rights, workspaces, elements and share links. Errors: { error: { code, message } }. OGC API - Processes: /processes, /jobs.',
      }, documented()),
    }),
  ];
}
