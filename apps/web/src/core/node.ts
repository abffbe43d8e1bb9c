/** One node of a cloud's octree on the client: where it is, what is loaded, what the renderer made of it. */
import type { HierarchyNode, Vec3 } from '../api.ts';
import type { LayerColumn } from '@vantage/codec';
import type { Box } from './frustum.ts';
import type { NodeResult } from './protocol.ts';

export const NodeState = { None: 0, Loading: 1, Loaded: 2, Failed: 3 } as const;
export type NodeState = (typeof NodeState)[keyof typeof NodeState];

/** The cloud's placement: its root cube (real coordinates) and the scene origin boxes are relative to. */
export interface CloudFrame { cube: { min: Vec3; size: Vec3 }; origin: Vec3 }

/** `C`: what the renderer holds for a loaded node (three.js: a THREE.Points). */
export class OctreeNode<C = unknown> {
  readonly children: (OctreeNode<C> | undefined)[] = new Array(8);
  readonly cubeMin: Vec3; readonly cubeSize: Vec3; readonly centre: Vec3;
  /** The node's data bounds, relative to the scene origin. */
  readonly box: Box;
  readonly level: number;
  /** Children's hierarchy is on a page not fetched yet. */
  hierarchyPending = false;
  hierarchyLoading = false;
  /** Failed loads so far, of the points and of the child hierarchy page. */
  failures = 0;
  hierarchyFailures = 0;
  state: NodeState = NodeState.None;
  content?: C;
  data?: NodeResult;
  /** Columns of attribute layers, fetched on demand by layer name (null: the layer has no values here). */
  readonly layers = new Map<string, Record<string, LayerColumn> | null>();
  /** Failed loads so far of a layer's columns, by layer name. */
  readonly layerFailures = new Map<string, number>();
  bytes = 0;
  lastVisible = -1;
  /** The frame during which the points arrived: until the next traversal the node is wanted, not yet drawn. */
  loadedFrame = -1;
  /** Adaptive point size: the finest spacing drawn below this node, overall and per octant. */
  minDrawnSpacing = 0;
  readonly octSpacing = new Array<number>(8).fill(0);

  /** `owner`: the cloud the node belongs to (a scene of several routes loads and evictions by it). */
  constructor(readonly info: HierarchyNode, readonly parent: OctreeNode<C> | undefined, readonly owner: CloudFrame) {
    const cloud = owner;
    const key = info.key;
    this.level = key.length - 1;
    const min: Vec3 = [...cloud.cube.min];
    const size: Vec3 = [...cloud.cube.size];
    for (let i = 1; i < key.length; i++) {
      const d = key.charCodeAt(i) - 48;
      size[0] /= 2; size[1] /= 2; size[2] /= 2;
      if (d & 4) min[0] += size[0];
      if (d & 2) min[1] += size[1];
      if (d & 1) min[2] += size[2];
    }
    this.cubeMin = min; this.cubeSize = size;
    this.centre = [min[0] + size[0] / 2, min[1] + size[1] / 2, min[2] + size[2] / 2];
    const o = cloud.origin;
    this.box = {
      min: [info.min[0] - o[0], info.min[1] - o[1], info.min[2] - o[2]],
      max: [info.max[0] - o[0], info.max[1] - o[1], info.max[2] - o[2]],
    };
  }

  get key(): string { return this.info.key; }
  get loaded(): boolean { return this.state === NodeState.Loaded; }
}
