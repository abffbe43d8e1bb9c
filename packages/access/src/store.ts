// The access database without the HTTP side (no express): what the CLI needs, cheap to load.
export { MIGRATIONS, openAccessDb, isPostgresUrl, type AccessDb } from './db.ts';
export { Users, LoginLimiter, USERNAME_RE } from './users.ts';
export { DatasetRights, type DatasetAcl, type GrantLevel } from './datasets.ts';
