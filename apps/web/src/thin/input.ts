/**
 * Looking around the phone viewer: drag (any pointer) turns, two fingers pinch the field of view, the wheel
 * zooms, a tap (a press that hardly moved) picks, a double tap walks forward; the device's orientation can
 * drive heading and pitch instead (after the iOS permission prompt, which must come from a button press); on a
 * desktop, arrow keys, + / − and W do the same.
 */
import { wrap360 } from '../panorama/link.ts';
import { clampFov, clampPitch, focalPx, orientationLook, type Look } from './camera.ts';

/** A press moving less than this (CSS px) is a tap, not a drag. */
const TAP_SLOP = 8;
/** Longest press that is still a tap (ms). */
const TAP_MS = 500;
/** Two taps closer than this in time (ms) and space (px) are a double tap; a single tap waits this long before it picks. */
const DOUBLE_MS = 280, DOUBLE_PX = 30;

export interface InputHandlers {
  look(): Look;
  setLook(l: Partial<Look>): void;
  tap(x: number, y: number): void;
  doubleTap(x: number, y: number): void;
}

export function attachInput(el: HTMLElement, h: InputHandlers): { orientation: DeviceLook } {
  const down = new Map<number, { x: number; y: number; x0: number; y0: number; t0: number }>();
  let pinch: { d0: number; fov0: number } | null = null;
  let moved = false;
  let lastTap: { x: number; y: number; t: number; timer: number } | null = null;
  const orientation = new DeviceLook(h);

  const spread = () => { const [a, b] = [...down.values()]; return Math.hypot(a.x - b.x, a.y - b.y); };

  el.addEventListener('pointerdown', (e) => {
    el.setPointerCapture(e.pointerId);
    down.set(e.pointerId, { x: e.clientX, y: e.clientY, x0: e.clientX, y0: e.clientY, t0: performance.now() });
    if (down.size === 1) moved = false;
    if (down.size === 2) { pinch = { d0: Math.max(1, spread()), fov0: h.look().fov }; moved = true; }
  });
  el.addEventListener('pointermove', (e) => {
    const p = down.get(e.pointerId);
    if (!p) return;
    const dx = e.clientX - p.x, dy = e.clientY - p.y;
    p.x = e.clientX; p.y = e.clientY;
    if (Math.hypot(p.x - p.x0, p.y - p.y0) > TAP_SLOP) moved = true;
    if (down.size >= 2 && pinch) {
      h.setLook({ fov: clampFov(pinch.fov0 * (pinch.d0 / Math.max(1, spread()))) });
    } else if (down.size === 1 && moved) {
      // The image follows the finger: a drag of one focal length turns by one radian.
      const l = h.look(), deg = 180 / Math.PI / focalPx(l, el.clientHeight);
      orientation.turned(-dx * deg);
      h.setLook({ heading: wrap360(l.heading - dx * deg), pitch: clampPitch(l.pitch + dy * deg) });
    }
  });
  const up = (e: PointerEvent) => {
    const p = down.get(e.pointerId);
    if (!p) return;
    down.delete(e.pointerId);
    if (down.size < 2) pinch = null;
    if (down.size === 1) for (const q of down.values()) { q.x0 = q.x; q.y0 = q.y; }
    if (e.type !== 'pointerup' || moved || down.size || performance.now() - p.t0 > TAP_MS) return;
    const now = performance.now();
    if (lastTap && now - lastTap.t < DOUBLE_MS && Math.hypot(e.clientX - lastTap.x, e.clientY - lastTap.y) < DOUBLE_PX) {
      clearTimeout(lastTap.timer); lastTap = null;
      h.doubleTap(e.clientX, e.clientY);
      return;
    }
    const x = e.clientX, y = e.clientY;
    lastTap = { x, y, t: now, timer: window.setTimeout(() => { lastTap = null; h.tap(x, y); }, DOUBLE_MS) };
  };
  el.addEventListener('pointerup', up);
  el.addEventListener('pointercancel', up);
  // Keys, for a desktop browser: arrows turn by 5°, + / − zoom, W walks (the same as a double tap).
  window.addEventListener('keydown', (e) => {
    if (e.altKey || e.ctrlKey || e.metaKey || (e.target as HTMLElement | null)?.closest?.('input, textarea, select')) return;
    const l = h.look();
    // [degrees turned, degrees up, zoom factor]
    const keys: Record<string, [number, number, number]> = {
      ArrowLeft: [-5, 0, 1], ArrowRight: [5, 0, 1], ArrowUp: [0, 5, 1], ArrowDown: [0, -5, 1], '+': [0, 0, 1 / 1.2], '=': [0, 0, 1 / 1.2], '-': [0, 0, 1.2],
    };
    const k = keys[e.key];
    if (k) {
      e.preventDefault();
      orientation.turned(k[0]);
      h.setLook({ heading: wrap360(l.heading + k[0]), pitch: clampPitch(l.pitch + k[1]), fov: clampFov(l.fov * k[2]) });
    } else if (e.key === 'w' || e.key === 'W') h.doubleTap(el.clientWidth / 2, el.clientHeight / 2);
  });
  el.addEventListener('wheel', (e) => {
    e.preventDefault();
    h.setLook({ fov: clampFov(h.look().fov * Math.exp(e.deltaY * 0.001)) });
  }, { passive: false });
  return { orientation };
}

type OrientationCtor = typeof DeviceOrientationEvent & { requestPermission?: () => Promise<'granted' | 'denied'> };

/** Heading and pitch from the device's orientation, relative to where the user looked when it was switched on. */
export class DeviceLook {
  on = false;
  private offset: number | null = null;
  private readonly listener = (e: DeviceOrientationEvent) => {
    if (e.alpha === null || e.beta === null || e.gamma === null) return;
    const l = orientationLook(e.alpha, e.beta, e.gamma);
    this.offset ??= this.h.look().heading - l.heading;
    this.h.setLook({ heading: wrap360(l.heading + this.offset), pitch: l.pitch });
  };

  constructor(private readonly h: InputHandlers) {}

  static available(): boolean { return typeof DeviceOrientationEvent !== 'undefined'; }

  /** A drag while the device steers turns the reference too. */
  turned(deg: number): void { if (this.offset !== null) this.offset += deg; }

  /** Switch on (asks for permission where the browser wants it: call from a click) or off; whether it is on. */
  async toggle(): Promise<boolean> {
    if (this.on) { window.removeEventListener('deviceorientation', this.listener); this.on = false; return false; }
    const ctor = DeviceOrientationEvent as OrientationCtor;
    if (typeof ctor.requestPermission === 'function' && (await ctor.requestPermission()) !== 'granted') {
      throw new Error('Motion: permission was not given');
    }
    this.offset = null;
    window.addEventListener('deviceorientation', this.listener);
    this.on = true;
    return true;
  }
}
