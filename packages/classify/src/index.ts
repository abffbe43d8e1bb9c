/** Surface categories on typed arrays: ground filter, height above ground, building / vegetation. */
export { FEATURE_SCALES, selectScales, eigenEntropy, smallestEigenvalue, type PointFeatures, type ScaleResult } from './features.ts';
export { UnionFind, NeighbourGrid } from './segments.ts';
export { classifyObjects, objectCandidates, vegetationClass, OBJECT_CLASS, OBJECT_PARAMETERS, KEPT_CLASSES, type ObjectsInput, type ObjectsResult } from './objects.ts';
