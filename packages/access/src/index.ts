export { MIGRATIONS, migrate, openAccessDb, type AccessDb } from './db.ts';
export { HttpError, type AccessErrorCode } from './errors.ts';
export { ANONYMOUS, type Principal, type ShareLinkInfo, type UserInfo } from './principal.ts';
export { ApiRoutes, route, sendHttpError, type Method, type RouteContext, type RouteDef } from './routes.ts';
export { atLeast, canViewDataset, datasetLevel, userDatasetLevel, type Level } from './rights.ts';
