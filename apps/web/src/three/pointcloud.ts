/**
 * The three.js renderer of the viewer core: a node's content is one THREE.Points in the cloud's group, at
 * (node centre − cloud origin), with the cloud's PointMaterial; the group carries the dataset's placement in
 * the scene (core/placement.ts); the camera becomes the core's plain view input.
 */
import * as THREE from 'three';
import { httpSource, type DatasetInfo } from '../api.ts';
import { PointCloudCore, fillValues, type Budgets, type Channel, type FrameStats, type NodeResult, type OctreeNode, type PayloadLoader, type SharedLoading, type ValueSource, type ViewInput } from '../core/index.ts';
import type { PointMaterial } from '../material.ts';

/** Per-point attributes the shader reads besides position and colour (a zero buffer when the dataset lacks one). */
const SHADER_ATTRIBUTES = ['intensity', 'classification', 'returnNumber', 'numberOfReturns'];

/** The camera as the core's view input (in the frame the camera lives in). */
export function viewInput(camera: THREE.PerspectiveCamera, viewportHeight: number, m4 = new THREE.Matrix4()): ViewInput {
  camera.updateMatrixWorld();
  m4.multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
  const p = camera.position;
  return {
    viewProjection: m4.elements, eye: [p.x, p.y, p.z], near: camera.near,
    pixelsPerUnit: viewportHeight / (2 * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2)),
  };
}

export class PointCloud extends PointCloudCore<THREE.Points> {
  readonly group = new THREE.Group();
  private m4 = new THREE.Matrix4();

  constructor(info: DatasetInfo, loader: PayloadLoader, readonly material: PointMaterial, shared?: SharedLoading<THREE.Points>) {
    super(info, httpSource(info), loader, undefined, shared);
    this.group.matrixAutoUpdate = false;
  }

  /** Where the dataset sits in the scene: its local frame → the scene's (4×4 column-major). */
  place(matrix: number[]): void {
    this.group.matrix.fromArray(matrix);
    this.group.matrixWorldNeedsUpdate = true;
  }

  /** Traverse for this camera (in the cloud's local frame) and viewport height in pixels. */
  updateView(camera: THREE.PerspectiveCamera, viewportHeight: number, b: Budgets): FrameStats {
    return this.update(viewInput(camera, viewportHeight, this.m4), b);
  }

  protected createContent(n: OctreeNode<THREE.Points>, r: NodeResult): THREE.Points {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(r.positions, 3));
    g.setAttribute('rgb', new THREE.BufferAttribute(r.rgb, 3, true));
    const zeros = () => new Uint8Array(r.count);
    for (const name of SHADER_ATTRIBUTES) g.setAttribute(name, new THREE.BufferAttribute((r.attrs[name] as Uint8Array) ?? zeros(), 1));
    const half = Math.max(...n.cubeSize) * 0.87;
    g.boundingSphere = new THREE.Sphere(new THREE.Vector3(), half);
    const pts = new THREE.Points(g, this.material);
    pts.frustumCulled = false;
    pts.matrixAutoUpdate = false;
    pts.position.set(n.centre[0] - this.origin[0], n.centre[1] - this.origin[1], n.centre[2] - this.origin[2]);
    pts.updateMatrix();
    pts.visible = false;
    // The material drawing it now (the display one, or its id-pass twin during a pick) gets the node's uniforms.
    pts.onBeforeRender = (_r, _s, _c, _g, material) => {
      const u = (material as THREE.ShaderMaterial).uniforms;
      u.uOctSpacing.value = n.octSpacing;
      if (u.uSlot) u.uSlot.value = (pts.userData.slot as number | undefined) ?? 0;
      (material as THREE.ShaderMaterial).uniformsNeedUpdate = true;
    };
    this.group.add(pts);
    return pts;
  }

  protected disposeContent(_n: OctreeNode<THREE.Points>, pts: THREE.Points): void {
    this.group.remove(pts);
    pts.geometry.dispose();
  }

  protected draw(visible: readonly OctreeNode<THREE.Points>[], previous: readonly OctreeNode<THREE.Points>[]): void {
    for (const n of previous) if (n.content) n.content.visible = false;
    for (const n of visible) n.content!.visible = true;
  }

  /**
   * The channel shader inputs (`value`, `mask`): one Float32 GPU buffer per node and channel, created the first
   * time the channel is used and refilled in place from the node's own arrays when its attribute changes (no
   * refetch, no leak).
   */
  protected setValues(n: OctreeNode<THREE.Points>, source: ValueSource | null, channel: Channel): void {
    const g = n.content!.geometry;
    let attr = g.getAttribute(channel) as THREE.BufferAttribute | undefined;
    if (!source) { if (attr) { (attr.array as Float32Array).fill(0); attr.needsUpdate = true; } return; }
    if (!attr) {
      attr = new THREE.BufferAttribute(new Float32Array(n.data!.count), 1);
      g.setAttribute(channel, attr);
      this.cache.charge(n, attr.array.byteLength);
    }
    fillValues(attr.array as Float32Array, source);
    attr.needsUpdate = true;
  }
}
