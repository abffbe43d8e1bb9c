/** Navigation: orbit, earth-like (pan on the ground plane, zoom to cursor) and fly (WASD + drag to look); mouse and touch. */
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';

export const NAV_MODES = ['orbit', 'earth', 'fly'] as const;
export type NavMode = (typeof NAV_MODES)[number];

export class Navigation {
  readonly orbit: OrbitControls;
  mode: NavMode = 'orbit';
  speed = 20; // m/s, set from the dataset size
  private keys = new Set<string>();
  private drag: { x: number; y: number } | null = null;

  constructor(readonly camera: THREE.PerspectiveCamera, readonly dom: HTMLElement) {
    this.orbit = new OrbitControls(camera, dom);
    this.orbit.zoomToCursor = true;
    this.orbit.enableDamping = false;
    this.orbit.maxPolarAngle = Math.PI;
    window.addEventListener('keydown', (e) => { if (!(e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement)) this.keys.add(e.code); });
    window.addEventListener('keyup', (e) => this.keys.delete(e.code));
    window.addEventListener('blur', () => this.keys.clear());
    dom.addEventListener('pointerdown', (e) => { if (this.mode === 'fly') { this.drag = { x: e.clientX, y: e.clientY }; dom.setPointerCapture(e.pointerId); } });
    dom.addEventListener('pointermove', (e) => {
      if (this.mode !== 'fly' || !this.drag) return;
      this.look((e.clientX - this.drag.x) * 0.004, (e.clientY - this.drag.y) * 0.004);
      this.drag = { x: e.clientX, y: e.clientY };
    });
    dom.addEventListener('pointerup', () => { this.drag = null; });
    this.setMode('orbit');
  }

  setMode(m: NavMode): void {
    this.mode = m;
    const o = this.orbit;
    o.enabled = m !== 'fly';
    // Touch, as the hints say: orbit — one finger orbits, two fingers pinch to zoom and move to pan (both at
    // once, OrbitControls' DOLLY_PAN); earth — one finger pans, two pinch and turn. Fly looks by dragging.
    if (m === 'earth') {
      o.mouseButtons = { LEFT: THREE.MOUSE.PAN, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.ROTATE };
      o.touches = { ONE: THREE.TOUCH.PAN, TWO: THREE.TOUCH.DOLLY_ROTATE };
      o.screenSpacePanning = false;
    } else {
      o.mouseButtons = { LEFT: THREE.MOUSE.ROTATE, MIDDLE: THREE.MOUSE.DOLLY, RIGHT: THREE.MOUSE.PAN };
      o.touches = { ONE: THREE.TOUCH.ROTATE, TWO: THREE.TOUCH.DOLLY_PAN };
      o.screenSpacePanning = true;
    }
  }

  /** Rotate the view direction around the camera (fly mode). */
  private look(dx: number, dy: number): void {
    const c = this.camera, t = this.orbit.target;
    const dir = t.clone().sub(c.position);
    const dist = dir.length();
    const sph = new THREE.Spherical().setFromCartesianCoords(dir.x, dir.z, -dir.y); // y-up spherical over (x, z, -y)
    sph.theta -= dx; sph.phi = THREE.MathUtils.clamp(sph.phi + dy, 0.01, Math.PI - 0.01);
    const v = new THREE.Vector3().setFromSpherical(sph);
    t.copy(c.position).add(new THREE.Vector3(v.x, -v.z, v.y).setLength(dist));
    c.lookAt(t);
  }

  /** Apply keyboard movement; returns whether the camera moved. */
  update(dt: number): boolean {
    const c = this.camera, t = this.orbit.target;
    let moved = false;
    if (this.keys.size) {
      const fwd = t.clone().sub(c.position).normalize();
      const right = fwd.clone().cross(c.up).normalize();
      const v = new THREE.Vector3();
      if (this.keys.has('KeyW') || this.keys.has('ArrowUp')) v.add(fwd);
      if (this.keys.has('KeyS') || this.keys.has('ArrowDown')) v.sub(fwd);
      if (this.keys.has('KeyD') || this.keys.has('ArrowRight')) v.add(right);
      if (this.keys.has('KeyA') || this.keys.has('ArrowLeft')) v.sub(right);
      if (this.keys.has('KeyE')) v.z += 1;
      if (this.keys.has('KeyQ')) v.z -= 1;
      if (v.lengthSq() > 0) {
        const boost = this.keys.has('ShiftLeft') || this.keys.has('ShiftRight') ? 4 : 1;
        v.normalize().multiplyScalar(this.speed * boost * Math.min(dt, 0.1));
        c.position.add(v); t.add(v); moved = true;
      }
    }
    if (this.orbit.enabled) this.orbit.update();
    else c.lookAt(t);
    return moved;
  }
}
