/**
 * Framing a box in the part of the view no panel covers: the camera looks down at the box from the south
 * (the fixed overview direction), and distance and sideways shift are refined until the corners of its
 * footprint (at mid height) project inside the free rectangle (90 % of it), centred there. Perspective makes the first guess inexact;
 * a few rounds settle it.
 */
import * as THREE from 'three';

export interface Rect { x0: number; y0: number; x1: number; y1: number }

/** Camera position and target (scene frame) framing `min`..`max` in `free` (CSS px of a `width`×`height` view). */
export function frameBox(camera: THREE.PerspectiveCamera, min: THREE.Vector3, max: THREE.Vector3, free: Rect, width: number, height: number):
  { position: THREE.Vector3; target: THREE.Vector3 } {
  const cam = camera.clone();
  cam.aspect = width / height; cam.clearViewOffset(); cam.updateProjectionMatrix();
  const centre = min.clone().add(max).multiplyScalar(0.5);
  const fw = Math.max(1, free.x1 - free.x0), fh = Math.max(1, free.y1 - free.y0);
  const tan = Math.tan(THREE.MathUtils.degToRad(cam.fov) / 2);
  // the footprint (not the bounding sphere): the data fills most of the free part
  const r = Math.max(max.x - min.x, max.y - min.y, (max.z - min.z) * 2) / 2 || 1;
  let d = 1.1 * (r / tan) * Math.max(height / fh, height / fw);
  const dir = new THREE.Vector3(0, -0.75, 0.66).normalize();
  const target = centre.clone();
  // the footprint at mid height: noise far above or below must not shrink the data on screen
  const corners = [0, 1, 2, 3].map((k) => new THREE.Vector3(k & 1 ? max.x : min.x, k & 2 ? max.y : min.y, centre.z));
  const p = new THREE.Vector3(), right = new THREE.Vector3(), up = new THREE.Vector3();
  for (let round = 0; round < 8; round++) {
    cam.position.copy(target).addScaledVector(dir, d);
    cam.up.set(0, 0, 1);
    cam.lookAt(target);
    cam.near = Math.max(d / 1000, 0.01); cam.far = d * 10 + r * 4;
    cam.updateProjectionMatrix(); cam.updateMatrixWorld();
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity, behind = false;
    for (const c of corners) {
      p.copy(c).project(cam);
      if (p.z > 1 || p.z < -1) behind = true;
      const sx = ((p.x + 1) / 2) * width, sy = ((1 - p.y) / 2) * height;
      x0 = Math.min(x0, sx); x1 = Math.max(x1, sx); y0 = Math.min(y0, sy); y1 = Math.max(y1, sy);
    }
    if (behind) { d *= 2; continue; }
    const scale = Math.max((x1 - x0) / (fw * 0.9), (y1 - y0) / (fh * 0.9));
    // move the image's centre to the free rectangle's centre: a camera moved right moves the image left
    const k = (2 * d * tan) / height; // metres per pixel at the target
    right.setFromMatrixColumn(cam.matrixWorld, 0); up.setFromMatrixColumn(cam.matrixWorld, 1);
    const dx = (free.x0 + free.x1) / 2 - (x0 + x1) / 2, dy = (free.y0 + free.y1) / 2 - (y0 + y1) / 2;
    target.addScaledVector(right, -dx * k).addScaledVector(up, dy * k);
    if (Math.abs(scale - 1) < 0.01 && Math.abs(dx) < 1 && Math.abs(dy) < 1) break;
    d *= scale;
  }
  return { position: target.clone().addScaledVector(dir, d), target };
}

/**
 * Near and far planes for the data: around the union box (centre and radius, scene frame); with several
 * datasets (`boxes`, real coordinates, and the eye in them), near from the closest one and far at most a
 * million times that, so that a dataset far from the others (another site, or one placed at its own
 * coordinates) does not push the near plane past the data in front.
 */
export function clipPlanes(eyeScene: THREE.Vector3, lo: THREE.Vector3, hi: THREE.Vector3, eye: number[], boxes: { min: number[]; max: number[] }[]): [number, number] {
  const centre = lo.clone().add(hi).multiplyScalar(0.5);
  const r = lo.distanceTo(hi) / 2;
  const d = eyeScene.distanceTo(centre);
  let far = d + r * 1.1;
  let near = Math.max(far / 20000, (d - r) * 0.9, 0.05);
  if (boxes.length > 1) {
    let closest = Infinity, closestFar = 0;
    for (const { min, max } of boxes) {
      const dmin = Math.hypot(...[0, 1, 2].map((k) => Math.max(min[k] - eye[k], 0, eye[k] - max[k])));
      const dmax = Math.hypot(...[0, 1, 2].map((k) => Math.max(Math.abs(eye[k] - min[k]), Math.abs(eye[k] - max[k]))));
      if (dmin < closest || (dmin === closest && dmax > closestFar)) { closest = dmin; closestFar = dmax; }
    }
    near = Math.max(0.05, Math.min(near, closest > 0 ? closest * 0.9 : closestFar / 20000));
    far = Math.min(far, near * 1e6);
  }
  return [Math.min(near, far / 2), far];
}

/** The largest rectangle of a `w`×`h` view beside (or above, or below) `covered` (what a panel covers), in which a square fits largest. */
export function freeRect(covered: Rect | null, w: number, h: number): Rect {
  const all = { x0: 0, y0: 0, x1: w, y1: h };
  const c = covered;
  if (!c || c.x1 <= c.x0 || c.y1 <= c.y0) return all;
  const options: Rect[] = [
    { x0: 0, y0: 0, x1: Math.max(1, c.x0), y1: h }, { x0: Math.min(w - 1, c.x1), y0: 0, x1: w, y1: h },
    { x0: 0, y0: 0, x1: w, y1: Math.max(1, c.y0) }, { x0: 0, y0: Math.min(h - 1, c.y1), x1: w, y1: h },
  ];
  // the data's footprint is roughly square
  return options.reduce((a, o) => (Math.min(o.x1 - o.x0, o.y1 - o.y0) > Math.min(a.x1 - a.x0, a.y1 - a.y0) ? o : a));
}
