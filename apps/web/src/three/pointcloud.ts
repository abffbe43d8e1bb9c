/**
 * The three.js renderer of the viewer core: a node's content is one THREE.Points in the cloud's group, at
 * (node centre − scene origin), with the shared PointMaterial; the camera becomes the core's plain view input.
 */
import * as THREE from 'three';
import { httpSource, type DatasetInfo } from '../api.ts';
import { PointCloudCore, fillValues, type Budgets, type Channel, type FrameStats, type NodeResult, type OctreeNode, type PayloadLoader, type ValueSource } from '../core/index.ts';
import type { PointMaterial } from '../material.ts';

/** Per-point attributes the shader reads besides position and colour (a zero buffer when the dataset lacks one). */
const SHADER_ATTRIBUTES = ['intensity', 'classification', 'returnNumber', 'numberOfReturns'];

export class PointCloud extends PointCloudCore<THREE.Points> {
  readonly group = new THREE.Group();
  private m4 = new THREE.Matrix4();

  constructor(info: DatasetInfo, loader: PayloadLoader, readonly material: PointMaterial) {
    super(info, httpSource(info), loader);
    this.group.matrixAutoUpdate = false;
  }

  /** Traverse for this camera (in the cloud's local frame) and viewport height in pixels. */
  updateView(camera: THREE.PerspectiveCamera, viewportHeight: number, b: Budgets): FrameStats {
    camera.updateMatrixWorld();
    this.m4.multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
    const p = camera.position;
    return this.update({
      viewProjection: this.m4.elements, eye: [p.x, p.y, p.z], near: camera.near,
      pixelsPerUnit: viewportHeight / (2 * Math.tan(THREE.MathUtils.degToRad(camera.fov) / 2)),
    }, b);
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
    pts.onBeforeRender = () => {
      this.material.uniforms.uOctSpacing.value = n.octSpacing;
      this.material.uniformsNeedUpdate = true;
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
