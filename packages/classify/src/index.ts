/** Surface categories on typed arrays: ground filter, height above ground, building / vegetation. */
export { FEATURE_SCALES, selectScales, eigenEntropy, eigenvalues3, type PointFeatures, type ScaleResults } from './features.ts';
export { UnionFind, NeighbourGrid } from './segments.ts';
export { classifyObjects, objectCandidates, vegetationClass, noiseClass, OBJECT_CLASS, OBJECT_PARAMETERS, KEPT_CLASSES, type ObjectsInput, type ObjectsResult } from './objects.ts';
export { groundFilter, rescueTerrain, GroundRaster, GroundSurface, GROUND_DEFAULTS, GROUND_BYTES_PER_CELL, type Coordinates, type CoordArray, type GroundOptions, type GroundResult, type GroundStats } from './ground.ts';
export { heightAboveGround, HagRaster, HagSurface, HAG_CELL, HAG_BYTES_PER_CELL, type HagOptions } from './hag.ts';
export { inpaint, open, openings, octagon, slopeOf, bilinear, type GridSpec } from './raster.ts';
