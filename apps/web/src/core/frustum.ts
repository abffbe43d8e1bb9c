/**
 * View frustum and box distance on plain numbers, so that the traversal needs no 3D library. The arithmetic
 * is three.js's own (Frustum.setFromProjectionMatrix for WebGL clip space, Frustum.intersectsBox,
 * Box3.distanceToPoint), operation for operation: a renderer on three.js selects exactly the nodes it did
 * when the traversal used three's classes (test/frustum.test.ts compares them).
 */
import type { Vec3 } from '../api.ts';

/** An axis-aligned box in the cloud's local frame. */
export interface Box { min: Vec3; max: Vec3 }

export class Frustum {
  /** Six planes (right, left, bottom, top, far, near) as normal x, y, z and constant, normalised. */
  readonly planes = new Float64Array(24);

  /** From a projection × view matrix: 16 numbers, column-major (three's `Matrix4.elements`), clip z in −w…w. */
  setFromMatrix(me: ArrayLike<number>): this {
    const [m0, m1, m2, m3, m4, m5, m6, m7, m8, m9, m10, m11, m12, m13, m14, m15] = Array.from(me);
    this.set(0, m3 - m0, m7 - m4, m11 - m8, m15 - m12);
    this.set(1, m3 + m0, m7 + m4, m11 + m8, m15 + m12);
    this.set(2, m3 + m1, m7 + m5, m11 + m9, m15 + m13);
    this.set(3, m3 - m1, m7 - m5, m11 - m9, m15 - m13);
    this.set(4, m3 - m2, m7 - m6, m11 - m10, m15 - m14);
    this.set(5, m3 + m2, m7 + m6, m11 + m10, m15 + m14);
    return this;
  }

  private set(i: number, x: number, y: number, z: number, w: number): void {
    const inv = 1.0 / Math.sqrt(x * x + y * y + z * z);
    const p = this.planes, o = i * 4;
    p[o] = x * inv; p[o + 1] = y * inv; p[o + 2] = z * inv; p[o + 3] = w * inv;
  }

  /** False when the box lies wholly outside one plane (its corner farthest along the normal is behind it). */
  intersectsBox(b: Box): boolean {
    const p = this.planes;
    for (let o = 0; o < 24; o += 4) {
      const x = p[o] > 0 ? b.max[0] : b.min[0];
      const y = p[o + 1] > 0 ? b.max[1] : b.min[1];
      const z = p[o + 2] > 0 ? b.max[2] : b.min[2];
      if (p[o] * x + p[o + 1] * y + p[o + 2] * z + p[o + 3] < 0) return false;
    }
    return true;
  }
}

/** Distance from a point to a box (0 inside). */
export function distanceToBox(b: Box, q: Vec3): number {
  const dx = Math.max(b.min[0], Math.min(b.max[0], q[0])) - q[0];
  const dy = Math.max(b.min[1], Math.min(b.max[1], q[1])) - q[1];
  const dz = Math.max(b.min[2], Math.min(b.max[2], q[2])) - q[2];
  return Math.sqrt(dx * dx + dy * dy + dz * dz);
}
