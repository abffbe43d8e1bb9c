/**
 * The three.js side of a workspace scene: every dataset's PointCloud (each with its own material, so its own
 * style) under one group, placed in the workspace frame, traversed and loaded together by the core's
 * SceneCore (one traversal, one point and memory budget).
 */
import * as THREE from 'three';
import type { DatasetInfo, Vec3 } from '../api.ts';
import { SceneCore, crsDefinition, placeDataset, type Budgets, type CrsInfo, type FrameStats, type Placement, type SceneMember } from '../core/index.ts';
import type { DecoderPool } from '../core/decoder-pool.ts';
import { PointMaterial } from '../material.ts';
import { PointCloud, viewInput } from './pointcloud.ts';

export interface SceneDataset {
  id: string; info: DatasetInfo; cloud: PointCloud; material: PointMaterial; member: SceneMember<THREE.Points>; placement: Placement;
  /** The dataset's box in the workspace frame (its corners exactly reprojected), computed once. */
  box: { min: Vec3; max: Vec3 };
}

export class PointScene {
  readonly core: SceneCore<THREE.Points>;
  readonly group = new THREE.Group();
  readonly datasets: SceneDataset[] = [];
  /** The workspace frame: real coordinates of the scene's (0, 0, 0), and its CRS (a proj4 definition, if any). */
  origin: Vec3 = [0, 0, 0];
  frameDef: string | undefined;
  onChange: () => void = () => {};
  private m4 = new THREE.Matrix4();

  constructor(private readonly pool: DecoderPool) {
    this.core = new SceneCore<THREE.Points>(pool);
    this.core.onChange = () => this.onChange();
    this.group.matrixAutoUpdate = false;
  }

  /**
   * Places the datasets in one frame: `frameCrs` when given (a workspace's render configuration), else the
   * first dataset's CRS; the origin is the first dataset's centre (whole metres) in that frame.
   */
  add(infos: DatasetInfo[], frameCrs?: CrsInfo): SceneDataset[] {
    const first = infos[0];
    if (!this.datasets.length && first) {
      this.frameDef = crsDefinition(frameCrs ?? first.crs);
      const centre = [0, 1, 2].map((i) => Math.round((first.min[i] + first.max[i]) / 2)) as Vec3;
      const p = frameCrs ? placeDataset({ crs: first.crs, origin: centre, min: first.min, max: first.max }, { def: this.frameDef, origin: [0, 0, 0] }) : null;
      this.origin = p ? (p.toFrame(centre).map(Math.round) as Vec3) : centre;
    }
    const added: SceneDataset[] = [];
    for (const info of infos) {
      const material = new PointMaterial();
      const cloud = new PointCloud(info, this.pool, material, this.core.shared);
      const placement = placeDataset({ crs: info.crs, origin: cloud.origin, min: info.min, max: info.max }, { def: this.frameDef, origin: this.origin });
      cloud.place(placement.matrix);
      cloud.onChange = () => this.onChange();
      material.uniforms.uOriginZ.value = this.origin[2];
      material.uniforms.uAttScale.value = Math.max(...info.cube.size) / info.gridSize / 8;
      const member = this.core.add(info.id, cloud, placement);
      this.group.add(cloud.group);
      const d: SceneDataset = { id: info.id, info, cloud, material, member, placement, box: { min: [0, 0, 0], max: [0, 0, 0] } };
      d.box = boxOf(this.corners(d));
      this.datasets.push(d);
      added.push(d);
    }
    return added;
  }

  dataset(id: string): SceneDataset | undefined { return this.datasets.find((d) => d.id === id); }

  setVisible(id: string, on: boolean): void {
    const d = this.dataset(id);
    if (!d) return;
    d.member.visible = on;
    d.cloud.group.visible = on;
  }

  /** Traverse every visible dataset for this camera (in the scene frame) and viewport height in pixels. */
  updateView(camera: THREE.PerspectiveCamera, viewportHeight: number, b: Budgets): FrameStats {
    return this.core.update(viewInput(camera, viewportHeight, this.m4), b);
  }

  /** A dataset's box corners in the workspace frame (exactly reprojected). */
  corners(d: SceneDataset): Vec3[] {
    const i = d.info, out: Vec3[] = [];
    for (const x of [i.min[0], i.max[0]]) for (const y of [i.min[1], i.max[1]]) for (const z of [i.min[2], i.max[2]]) out.push(d.placement.toFrame([x, y, z]));
    return out;
  }

  /**
   * The box (workspace frame) of the visible datasets, or of one. `placedOnly`: without those placed at their
   * own coordinates (no usable CRS: they may lie anywhere, e.g. millions of metres off) while others are placed.
   */
  bounds(only?: string, placedOnly = false): { min: Vec3; max: Vec3 } | null {
    let list = this.datasets.filter((d) => (only ? d.id === only : d.member.visible));
    if (placedOnly && list.some((d) => !d.placement.note)) list = list.filter((d) => !d.placement.note);
    return list.length ? boxOf(list.flatMap((d) => [d.box.min, d.box.max])) : null;
  }
}

function boxOf(points: Vec3[]): { min: Vec3; max: Vec3 } {
  const min: Vec3 = [Infinity, Infinity, Infinity], max: Vec3 = [-Infinity, -Infinity, -Infinity];
  for (const c of points) for (let k = 0; k < 3; k++) { min[k] = Math.min(min[k], c[k]); max[k] = Math.max(max[k], c[k]); }
  return { min, max };
}
