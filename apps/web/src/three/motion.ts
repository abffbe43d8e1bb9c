/**
 * Camera motion the viewer animates or reports: `flyTo`'s smooth transition (eased, a fixed duration), and
 * the throttled camera-change callbacks (presence heartbeats need no more than a few a second, and the last
 * pose after the camera stops).
 */
import * as THREE from 'three';

export class CameraMotion<T> {
  private flight: { from: [THREE.Vector3, THREE.Vector3]; to: [THREE.Vector3, THREE.Vector3]; t0: number; ms: number } | null = null;
  private listeners = new Set<(c: T) => void>();
  private timer = 0;
  private sent = 0;

  constructor(private readonly throttleMs: number) {}

  fly(from: [THREE.Vector3, THREE.Vector3], to: [THREE.Vector3, THREE.Vector3], ms = 600): void {
    this.flight = { from: [from[0].clone(), from[1].clone()], to, t0: performance.now(), ms };
  }

  stop(): void { this.flight = null; }

  /** Moves camera and target along the flight, if one is under way; whether it did. */
  step(camera: THREE.PerspectiveCamera, target: THREE.Vector3): boolean {
    const f = this.flight;
    if (!f) return false;
    const t = Math.min(1, (performance.now() - f.t0) / f.ms), e = t * t * (3 - 2 * t);
    camera.position.lerpVectors(f.from[0], f.to[0], e);
    target.lerpVectors(f.from[1], f.to[1], e);
    camera.lookAt(target);
    if (t >= 1) this.flight = null;
    return true;
  }

  listen(cb: (c: T) => void): () => void {
    this.listeners.add(cb);
    return () => { this.listeners.delete(cb); };
  }

  /** The camera moved: report `pose()` now or, within the throttle, once it is over. */
  moved(pose: () => T): void {
    if (!this.listeners.size) return;
    const send = () => { this.sent = performance.now(); this.timer = 0; const c = pose(); for (const f of this.listeners) f(c); };
    const since = performance.now() - this.sent;
    if (since >= this.throttleMs) send();
    else if (!this.timer) this.timer = window.setTimeout(send, this.throttleMs - since);
  }
}
