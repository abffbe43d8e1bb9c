/**
 * The three.js view's camera (a position and an orbit target, workspace frame) as Cesium's (a position in
 * ECEF, a direction and an up) and back, so that switching views keeps what is seen. The up vector is the
 * local vertical made orthogonal to the view direction, as the three.js view's z-up orbit camera has it.
 * Going back, the target is the point of the view ray nearest the data's centre: the three.js view orbits
 * around it, and a globe camera has no target of its own.
 */
import {
  Cartesian3, Ellipsoid, type Camera,
} from 'cesium';
import type { Vec3 } from '../api.ts';
import type { GlobeFrame } from './frame.ts';

export interface Pose { position: Vec3; target: Vec3 }

/** Position, direction and up in ECEF for a frame pose. */
export function poseToCesium(frame: GlobeFrame, pose: Pose): { destination: Cartesian3; orientation: { direction: Cartesian3; up: Cartesian3 } } {
  const p = frame.toEcef(pose.position), t = frame.toEcef(pose.target);
  const dir = Cartesian3.normalize(Cartesian3.subtract(t, p, new Cartesian3()), new Cartesian3());
  const vertical = Ellipsoid.WGS84.geodeticSurfaceNormal(p, new Cartesian3());
  let right = Cartesian3.cross(dir, vertical, new Cartesian3());
  // Looking straight down (or up): the frame's north is up on the screen.
  if (Cartesian3.magnitude(right) < 1e-6) {
    const north = Cartesian3.subtract(frame.toEcef([pose.position[0], pose.position[1] + 1, pose.position[2]]), p, new Cartesian3());
    right = Cartesian3.cross(dir, north, new Cartesian3());
  }
  Cartesian3.normalize(right, right);
  const up = Cartesian3.normalize(Cartesian3.cross(right, dir, new Cartesian3()), new Cartesian3());
  return { destination: p, orientation: { direction: dir, up } };
}

export function setCesiumCamera(camera: Camera, frame: GlobeFrame, pose: Pose): void {
  camera.setView(poseToCesium(frame, pose));
}

/** The frame pose of Cesium's camera: its position, and the target on its view ray nearest `centre` (frame). */
export function cesiumToPose(frame: GlobeFrame, position: Cartesian3, direction: Cartesian3, centre: Vec3): Pose {
  const c = frame.toEcef(centre);
  const toC = Cartesian3.subtract(c, position, new Cartesian3());
  let d = Cartesian3.dot(toC, direction);
  // The data behind the camera (or nearly at it): a target ahead at the distance of the data.
  if (d < 1) d = Math.max(1, Cartesian3.magnitude(toC));
  const t = Cartesian3.add(position, Cartesian3.multiplyByScalar(direction, d, new Cartesian3()), new Cartesian3());
  return { position: frame.fromEcef(position), target: frame.fromEcef(t) };
}
