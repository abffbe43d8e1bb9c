// The HTTP side other API packages share (the tile API): the error class and its JSON answer, the route
// table. Cheap to load: no database.
export { HttpError, sendHttpError, type AccessErrorCode, type HttpErrorCode } from './errors.ts';
// The id rule of workspaces (and the other resources of this API), for routes of other packages under /api/workspaces.
export { Id as ResourceId } from './schemas.ts';
export {
  ApiRoutes, route, type AnyRoute, type ApiRoutesOptions, type InputPart, type Method, type RouteContext, type RouteDef,
} from './routes.ts';
