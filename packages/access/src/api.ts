/**
 * The collaborative REST API: one route table (handlers, zod validation, OpenAPI) over the access services,
 * a module per resource in api/ (each a function from the shared services to its route definitions).
 */
import type { AccessControl } from './control.ts';
import { ApiRoutes } from './routes.ts';
import { contextFileRoutes } from './api/context-files.ts';
import { datasetRightsRoutes } from './api/dataset-rights.ts';
import { elementRoutes } from './api/elements.ts';
import { eventRoutes } from './api/events.ts';
import { geojsonRoutes } from './api/geojson.ts';
import { linkRoutes } from './api/links.ts';
import { memberRoutes } from './api/members.ts';
import { metaRoutes } from './api/meta.ts';
import { presenceRoutes } from './api/presence.ts';
import { sessionRoutes } from './api/sessions.ts';
import { apiDeps } from './api/shared.ts';
import { tokenRoutes } from './api/tokens.ts';
import { userRoutes } from './api/users.ts';
import { workspaceRoutes } from './api/workspaces.ts';

/**
 * Derived values of a measurement (lengths, areas, volumes, profiles). `canView` says whether the caller may
 * read a dataset's points; volume and profile read them.
 */
export type MeasureFn = (data: unknown, ctx: { canView: (datasetId: string) => Promise<boolean>; workspaceDatasets: string[] }) => Promise<unknown>;

/** The table, in the order routes are matched and documented. */
export function buildRoutes(ac: AccessControl): ApiRoutes {
  const api = new ApiRoutes();
  const d = apiDeps(ac);
  return api.add(
    ...sessionRoutes(d),
    ...userRoutes(d),
    ...tokenRoutes(d),
    ...datasetRightsRoutes(d),
    ...workspaceRoutes(d),
    ...memberRoutes(d),
    ...geojsonRoutes(d),
    ...contextFileRoutes(d),
    ...elementRoutes(d),
    ...eventRoutes(d),
    ...presenceRoutes(d),
    ...linkRoutes(d),
    ...metaRoutes(api, () => ac.opts.documentedRoutes?.()),
  );
}
