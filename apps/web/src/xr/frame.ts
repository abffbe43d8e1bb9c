/**
 * The headset's frame against the dataset's. three.js's XR reference space is y up, and the user looks along
 * −z when the session starts; that start direction is the panorama's heading (the image centre, projection
 * rules in packages/panorama/src/projection.ts). So a direction (x, y, z) of the XR space is, in the world frame
 * (x east, y north, z up): x·right + y·up − z·forward, with forward the heading's horizontal unit vector and
 * right that turned 90° clockwise.
 */
import { directionToPixel, headingAxes, type PanoramaView } from '@vantage/panorama/projection';
import type { Vec3 } from '../api.ts';

/** XR-space direction → world direction (unit when the input is). */
export function xrToWorld(d: Vec3, headingDeg: number): Vec3 {
  const { f, r } = headingAxes(headingDeg);
  return [d[0] * r[0] - d[2] * f[0], d[0] * r[1] - d[2] * f[1], d[1]];
}

/** World direction → XR-space direction (the inverse of xrToWorld). */
export function worldToXr(w: Vec3, headingDeg: number): Vec3 {
  const { f, r } = headingAxes(headingDeg);
  return [w[0] * r[0] + w[1] * r[1], w[2], -(w[0] * f[0] + w[1] * f[1])];
}

/**
 * The left-eye pixel (integer column and row of the whole ODS image) showing what lies along a world
 * direction: projection.ts's directionToPixel (a ray leaving the viewing circle tangentially in that
 * direction), so the pick asks for the pixel the server drew there.
 */
export function leftEyePixel(view: PanoramaView, dir: Vec3): { u: number; v: number } {
  const p = directionToPixel(view, dir, 'left');
  const u = Math.min(view.width - 1, Math.max(0, Math.floor(p.x)));
  const v = Math.min(view.height / 2 - 1, Math.max(0, Math.floor(p.y)));
  return { u, v };
}
