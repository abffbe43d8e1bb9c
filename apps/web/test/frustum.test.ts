/**
 * The core's frustum and box distance against three.js's own classes, bit for bit: the three.js renderer
 * selects exactly the nodes the viewer selected when its traversal used THREE.Frustum and THREE.Box3.
 */
import * as THREE from 'three';
import { describe, expect, it } from 'vitest';
import { Frustum, distanceToBox, type Box } from '../src/core/index.ts';
import { rng } from '../../../tests/random.ts';

describe('core frustum', () => {
  it('culls and measures exactly as THREE.Frustum and THREE.Box3 do', () => {
    const r = rng(5);
    const camera = new THREE.PerspectiveCamera(60, 1.5, 0.1, 10000);
    const m = new THREE.Matrix4();
    let inside = 0, outside = 0;
    for (let k = 0; k < 200; k++) {
      camera.fov = 20 + r() * 80; camera.aspect = 0.5 + r() * 2; camera.near = 0.05 + r(); camera.far = 100 + r() * 5000;
      camera.position.set((r() - 0.5) * 800, (r() - 0.5) * 800, r() * 400);
      camera.up.set(0, 0, 1);
      camera.lookAt((r() - 0.5) * 200, (r() - 0.5) * 200, 0);
      camera.updateProjectionMatrix(); camera.updateMatrixWorld();
      m.multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
      const ours = new Frustum().setFromMatrix(m.elements);
      const theirs = new THREE.Frustum().setFromProjectionMatrix(m);
      theirs.planes.forEach((p, i) => expect([...ours.planes.subarray(i * 4, i * 4 + 4)]).toEqual([p.normal.x, p.normal.y, p.normal.z, p.constant]));
      const eye: [number, number, number] = [camera.position.x, camera.position.y, camera.position.z];
      for (let j = 0; j < 50; j++) {
        const min: [number, number, number] = [(r() - 0.5) * 1000, (r() - 0.5) * 1000, (r() - 0.5) * 300];
        const s = r() * 100;
        const box: Box = { min, max: [min[0] + s, min[1] + s * r(), min[2] + s * r()] };
        const b3 = new THREE.Box3(new THREE.Vector3(...box.min), new THREE.Vector3(...box.max));
        const hit = ours.intersectsBox(box);
        expect(hit).toBe(theirs.intersectsBox(b3));
        if (hit) inside++; else outside++;
        expect(distanceToBox(box, eye)).toBe(b3.distanceToPoint(camera.position));
      }
    }
    // both outcomes were exercised
    expect(inside).toBeGreaterThan(500);
    expect(outside).toBeGreaterThan(500);
  });
});
