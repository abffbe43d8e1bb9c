/**
 * Change-region outlines in three.js: one LineSegments per sign (raised red, lowered blue, other yellow), in
 * the scene's local frame (each vertex placed as its dataset is). Drawn in an overlay pass after the points (viewer.ts),
 * without depth test, so an outline is never hidden by the points it encloses.
 */
import * as THREE from 'three';
import { outlineSegments, type RegionOutline } from '../core/regions.ts';
import type { Vec3 } from '../api.ts';

export const REGION_COLORS = { raised: 0xff2a2a, lowered: 0x2a7fff, other: 0xffd400 } as const;

/**
 * A plain colour, written as given: like the points' material, no colour-space conversion (a built-in line
 * material would lighten it on the way to the sRGB canvas, and the palette would no longer match the legend).
 */
function lineMaterial(color: number): THREE.ShaderMaterial {
  return new THREE.ShaderMaterial({
    glslVersion: THREE.GLSL3,
    depthTest: false, depthWrite: false,
    uniforms: { uColor: { value: new THREE.Color(color) } },
    vertexShader: /* glsl */ `void main() { gl_Position = projectionMatrix * modelViewMatrix * vec4(position, 1.0); }`,
    fragmentShader: /* glsl */ `precision highp float; uniform vec3 uColor; out vec4 outColor; void main() { outColor = vec4(uColor, 1.0); }`,
  });
}

export class RegionOutlines {
  readonly group = new THREE.Group();
  /** Vertices drawn (for the test hook). */
  vertices = 0;

  constructor() { this.group.matrixAutoUpdate = false; }

  /**
   * Replace the outlines; `height` gives the z of a vertex without one (real dataset coordinates), `place`
   * carries a real dataset point into the scene's floats (the dataset's placement).
   */
  set(outlines: RegionOutline[], place: (p: Vec3) => Vec3, height: (x: number, y: number) => number): void {
    this.clear();
    for (const [sign, pos] of outlineSegments(outlines, height, place)) {
      const g = new THREE.BufferGeometry();
      g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
      const color = sign > 0 ? REGION_COLORS.raised : sign < 0 ? REGION_COLORS.lowered : REGION_COLORS.other;
      const lines = new THREE.LineSegments(g, lineMaterial(color));
      lines.frustumCulled = false;
      this.group.add(lines);
      this.vertices += pos.length / 3;
    }
  }

  clear(): void {
    for (const c of [...this.group.children]) {
      const l = c as THREE.LineSegments;
      l.geometry.dispose();
      (l.material as THREE.Material).dispose();
      this.group.remove(l);
    }
    this.vertices = 0;
  }
}
