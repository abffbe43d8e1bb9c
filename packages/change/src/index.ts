export { buildGrid, nearest, forEachInBox, lowerBound, type PointGrid } from './grid.ts';
export { c2c, type C2CResult } from './c2c.ts';
export { normalsAt, smallestEigenvector, type NormalOptions } from './normals.ts';
export { m3c2, type M3C2Options, type M3C2Result } from './m3c2.ts';
export { autoScales, cylinderRadiusOf, scalesOf, objectHeight, pointSpacing, registrationFromDistances, POINTS_PER_CYLINDER, type M3C2Scales } from './auto.ts';
export { TileLayout, TiledCloud, c2cTile, m3c2Tile, voxelCores, type SharedTileTask, type SharedTiles, type TileOptions, type TileResult, type TileTask } from './tile.ts';
export { ChangeKernel, loadChangeKernel } from './kernel.ts';
export { changeRegions, type ChangeRegion, type RegionOptions, type RegionsResult } from './regions.ts';
export { filterConfusion, filterMetrics, type FilterConfusion, type FilterMetrics } from './isprs.ts';
