/**
 * The id pass of picking (core/pick.ts decodes it): rendered only when a pick is asked for, into an RGBA32UI
 * target, with each dataset's id-pass material (same shader inputs as what is seen: sizes, shapes, hidden
 * classes, masks). Only a small window around the cursor is drawn (the camera's view offset), wide enough
 * that a point whose centre lies outside the read 5×5 but whose sprite covers it is still drawn there
 * (sprites are at most 48 px; GL drops a point whose centre is outside the viewport).
 */
import * as THREE from 'three';
import { decodePickWindow, type OctreeNode, type PickHit } from '../core/index.ts';
import type { PointCloud } from './pointcloud.ts';

/** Pixels read around the cursor, and the margin drawn around them (half the largest sprite). */
const READ = 5, MARGIN = 24;
const SIZE = READ + 2 * MARGIN;

export class PickPass {
  readonly target = new THREE.WebGLRenderTarget(SIZE, SIZE, {
    type: THREE.UnsignedIntType, format: THREE.RGBAIntegerFormat, internalFormat: 'RGBA32UI',
    depthBuffer: true, minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter, generateMipmaps: false,
  });
  private readonly pixels = new Uint32Array(READ * READ * 4);

  /**
   * The point drawn nearest to buffer pixel (x, y) (from the top left), as drawn by the last traversal:
   * its cloud, node and index, or null.
   */
  pick(renderer: THREE.WebGLRenderer, scene: THREE.Scene, camera: THREE.PerspectiveCamera, clouds: PointCloud[], x: number, y: number):
    { cloud: PointCloud; node: OctreeNode<THREE.Points>; hit: PickHit } | null {
    const slots: [PointCloud, OctreeNode<THREE.Points>][] = [];
    const swapped: [THREE.Points, THREE.Material | THREE.Material[]][] = [];
    for (const c of clouds) {
      if (!c.group.visible) continue;
      for (const n of c.drawn) {
        const pts = n.content;
        if (!pts) continue;
        pts.userData.slot = slots.length;
        slots.push([c, n]);
        swapped.push([pts, pts.material]);
        pts.material = c.material.pickMaterial;
      }
    }
    const buf = renderer.getDrawingBufferSize(new THREE.Vector2());
    const px = Math.floor(x), py = Math.floor(y);
    const clear = renderer.getClearColor(new THREE.Color()), alpha = renderer.getClearAlpha();
    const overlay = new Set<THREE.Object3D>(); // anything that is not a point cloud stays out of the id pass
    for (const o of scene.children) if (!clouds.some((c) => c.group === o || o.children.includes(c.group)) && o.visible) { overlay.add(o); o.visible = false; }
    try {
      camera.setViewOffset(buf.x, buf.y, px - MARGIN - (READ >> 1), py - MARGIN - (READ >> 1), SIZE, SIZE);
      renderer.setRenderTarget(this.target);
      renderer.setClearColor(0x000000, 0);
      renderer.clear(true, true, false);
      renderer.render(scene, camera);
      const gl = renderer.getContext() as WebGL2RenderingContext;
      gl.readPixels(MARGIN, MARGIN, READ, READ, gl.RGBA_INTEGER, gl.UNSIGNED_INT, this.pixels);
    } finally {
      camera.clearViewOffset();
      renderer.setRenderTarget(null);
      renderer.setClearColor(clear, alpha);
      for (const [pts, m] of swapped) { pts.material = m; delete pts.userData.slot; }
      for (const o of overlay) o.visible = true;
    }
    const hit = decodePickWindow(this.pixels, READ, READ);
    if (!hit || !slots[hit.slot]) return null;
    const [cloud, node] = slots[hit.slot];
    return { cloud, node, hit };
  }

  dispose(): void { this.target.dispose(); }
}
