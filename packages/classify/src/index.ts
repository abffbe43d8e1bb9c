/** Surface categories on typed arrays: ground filter, height above ground, building / vegetation. */
export { groundFilter, rescueTerrain, GROUND_DEFAULTS, type Coordinates, type CoordArray, type GroundOptions, type GroundResult } from './ground.ts';
export { inpaint, open, openings, octagon, slopeOf, bilinear, type GridSpec } from './raster.ts';
