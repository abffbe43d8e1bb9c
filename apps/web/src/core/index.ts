/** The viewer core: everything of a point-cloud client but the drawing (no three.js; see README.md). */
export { CHANNELS, PointCloudCore, type Channel, type FrameStats, type SharedLoading } from './cloud.ts';
export { NodeCache } from './cache.ts';
export { Frustum, distanceToBox, type Box } from './frustum.ts';
export { Hierarchy } from './hierarchy.ts';
export { LoadQueue } from './loader.ts';
export { NodeState, OctreeNode, type CloudFrame } from './node.ts';
export type { LayerRequest, LayerResult, NodeRequest, NodeResult, PayloadLoader, TileSource } from './protocol.ts';
export { RETRIES, RetryTimer, retryDelayMs, type Timer } from './retry.ts';
export { adaptSpacing, traverse, traverseMany, type Budgets, type Traversal, type TraversalEntry, type ViewInput } from './traversal.ts';
export { NO_DATA_VALUE, fillValues, type ValueSource } from './values.ts';
export { HeightGrid, outlineSegments, regionOutlines, regionSign, type RegionCollection, type RegionOutline } from './regions.ts';
export { SceneCore, type SceneMember } from './scene.ts';
export { crsDefinition, crsFromConfig, invertAffine, multiply, placeDataset, transformPoint, type CrsInfo, type Placement } from './placement.ts';
export { decodePickWindow, type PickHit, type PickResult } from './pick.ts';
export type { PointRequest, PointResult } from './protocol.ts';
