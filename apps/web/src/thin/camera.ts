/**
 * The phone viewer's camera: a pinhole at the panorama's position looking along `heading` (compass degrees,
 * clockwise from grid north, as in @vantage/panorama/projection) and `pitch` (degrees, + up), `fov` the
 * vertical field of view in degrees. Screen pixels ↔ world directions; the panorama's own pixel rules stay in
 * projection.ts (the shader in display.ts is their GPU form for the equirect image).
 */
import type { Vec3 } from '../api.ts';
import { compassLook } from '../panorama/link.ts';

export type V3 = Vec3;

export interface Look { heading: number; pitch: number; fov: number }

export const FOV_MIN = 20, FOV_MAX = 100, PITCH_MAX = 89;

const RAD = Math.PI / 180;

export const clampFov = (f: number): number => Math.min(FOV_MAX, Math.max(FOV_MIN, f));
export const clampPitch = (p: number): number => Math.min(PITCH_MAX, Math.max(-PITCH_MAX, p));

/** The camera's look, right and up vectors in the world frame (x east, y north, z up). */
export function basis(l: Look): { f: V3; r: V3; u: V3 } {
  const h = l.heading * RAD, p = l.pitch * RAD;
  const f: V3 = [Math.sin(h) * Math.cos(p), Math.cos(h) * Math.cos(p), Math.sin(p)];
  const r: V3 = [Math.cos(h), -Math.sin(h), 0];
  // up = r × f (right-handed: heading 0, pitch 0 gives +z)
  const u: V3 = [r[1] * f[2] - r[2] * f[1], r[2] * f[0] - r[0] * f[2], r[0] * f[1] - r[1] * f[0]];
  return { f, r, u };
}

/** Pixels per radian at the screen centre for a viewport `height` px tall. */
export const focalPx = (l: Look, height: number): number => height / 2 / Math.tan((l.fov * RAD) / 2);

/** The unit world direction through CSS pixel (x, y) of a w × h viewport. */
export function screenRay(l: Look, w: number, h: number, x: number, y: number): V3 {
  const { f, r, u } = basis(l);
  const fp = focalPx(l, h);
  const a = (x - w / 2) / fp, b = (h / 2 - y) / fp;
  const d: V3 = [f[0] + r[0] * a + u[0] * b, f[1] + r[1] * a + u[1] * b, f[2] + r[2] * a + u[2] * b];
  const n = Math.hypot(d[0], d[1], d[2]);
  return [d[0] / n, d[1] / n, d[2] / n];
}

/** CSS pixel of a world direction, or null when it is behind the camera. */
export function directionToScreen(l: Look, w: number, h: number, d: V3): [number, number] | null {
  const { f, r, u } = basis(l);
  const z = d[0] * f[0] + d[1] * f[1] + d[2] * f[2];
  if (z <= 1e-6) return null;
  const fp = focalPx(l, h);
  return [w / 2 + ((d[0] * r[0] + d[1] * r[1] + d[2] * r[2]) / z) * fp, h / 2 - ((d[0] * u[0] + d[1] * u[1] + d[2] * u[2]) / z) * fp];
}

/**
 * Width of the equirect panorama that matches the screen: one texel per device pixel at the screen centre
 * (2π · focal length in device pixels), in steps of 512 so that a small zoom reuses the cached render, between
 * `min` and `max` (4096, or less where the GPU's texture limit is lower).
 */
export function panoramaWidth(l: Look, cssHeight: number, dpr: number, min: number, max: number): number {
  const w = 2 * Math.PI * focalPx(l, cssHeight * dpr);
  return Math.max(min, Math.min(max, Math.ceil(w / 512) * 512));
}

/**
 * The look of a phone held by the user (W3C DeviceOrientation: intrinsic Z-X'-Y'' rotation by alpha, beta,
 * gamma from the earth frame x east, y north, z up): the back camera's direction −z of the device, as heading
 * and pitch. Roll is ignored (the image stays level).
 */
export function orientationLook(alpha: number, beta: number, gamma: number): { heading: number; pitch: number } {
  const a = alpha * RAD, b = beta * RAD, g = gamma * RAD;
  const x = -Math.cos(a) * Math.sin(g) - Math.sin(a) * Math.sin(b) * Math.cos(g);
  const y = -Math.sin(a) * Math.sin(g) + Math.cos(a) * Math.sin(b) * Math.cos(g);
  const z = -Math.cos(b) * Math.cos(g);
  const l = compassLook([x, y, z]);
  return { heading: l.heading, pitch: clampPitch(l.pitch) };
}
