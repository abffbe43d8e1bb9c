export { buildGrid, nearest, forEachInBox, type PointGrid } from './grid.ts';
export { c2c, type C2CResult } from './c2c.ts';
export { normalsAt, smallestEigenvector, type NormalOptions } from './normals.ts';
export { m3c2, type M3C2Options, type M3C2Result } from './m3c2.ts';
export { filterConfusion, filterMetrics, type FilterConfusion, type FilterMetrics } from './isprs.ts';
