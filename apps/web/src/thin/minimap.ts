/**
 * The small map of the datasets' footprint (north up): the viewpoints the server offers as dots, where the
 * user stands and which way they look. A tap near a dot jumps there.
 */
import type { Look, V3 } from './camera.ts';
import type { Viewpoints } from '../panorama/requests.ts';

const SIZE = 132, PAD = 8, HIT_PX = 18;

export class MiniMap {
  readonly canvas: HTMLCanvasElement;
  private data: Viewpoints | null = null;
  private here: V3 | null = null;
  private look: Look | null = null;

  constructor(parent: HTMLElement, private readonly onJump: (position: V3) => void) {
    const c = document.createElement('canvas');
    c.id = 'thin-map';
    c.setAttribute('aria-label', 'Map of viewpoints: tap a dot to go there');
    this.canvas = c;
    parent.append(c);
    c.addEventListener('pointerdown', (e) => e.stopPropagation());
    c.addEventListener('click', (e) => {
      const r = c.getBoundingClientRect();
      const hit = this.nearest(e.clientX - r.left, e.clientY - r.top);
      if (hit) this.onJump(hit);
    });
  }

  set(data: Viewpoints): void { this.data = data; this.draw(); }

  update(here: V3 | null, look: Look): void { this.here = here; this.look = look; this.draw(); }

  /** World x, y → map CSS px (the footprint fitted into the square, aspect kept). */
  private toMap(): ((x: number, y: number) => [number, number]) | null {
    if (!this.data) return null;
    const [x0, y0, x1, y1] = this.data.bounds;
    const s = (SIZE - 2 * PAD) / Math.max(x1 - x0, y1 - y0, 1e-9);
    const ox = PAD + (SIZE - 2 * PAD - (x1 - x0) * s) / 2, oy = PAD + (SIZE - 2 * PAD - (y1 - y0) * s) / 2;
    return (x, y) => [ox + (x - x0) * s, SIZE - oy - (y - y0) * s];
  }

  /** The viewpoint whose dot is nearest a map pixel, if one is within reach of a finger. */
  nearest(mx: number, my: number): V3 | null {
    const m = this.toMap();
    if (!m || !this.data) return null;
    let best: V3 | null = null, bd = HIT_PX;
    for (const v of this.data.viewpoints) {
      const [x, y] = m(v.position[0], v.position[1]);
      const d = Math.hypot(x - mx, y - my);
      if (d < bd) { bd = d; best = v.position; }
    }
    return best;
  }

  /** Map pixel of a world position (for the tests and the hook). */
  mapPixel(p: V3): [number, number] | null { const m = this.toMap(); return m ? m(p[0], p[1]) : null; }

  private draw(): void {
    const c = this.canvas, dpr = window.devicePixelRatio || 1;
    if (c.width !== SIZE * dpr) { c.width = c.height = SIZE * dpr; }
    const g = c.getContext('2d')!;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, SIZE, SIZE);
    const m = this.toMap();
    if (!m || !this.data) return;
    const [x0, y0, x1, y1] = this.data.bounds;
    const [ax, ay] = m(x0, y1), [bx, by] = m(x1, y0);
    g.strokeStyle = 'rgba(255,255,255,0.35)';
    g.strokeRect(ax, ay, bx - ax, by - ay);
    g.fillStyle = '#8fb8ff';
    for (const v of this.data.viewpoints) {
      const [x, y] = m(v.position[0], v.position[1]);
      g.beginPath(); g.arc(x, y, 2.5, 0, 2 * Math.PI); g.fill();
    }
    if (this.here && this.look) {
      const [x, y] = m(this.here[0], this.here[1]);
      // the look as a wedge: compass heading (clockwise from north) → canvas angle (clockwise from +x)
      const a = ((this.look.heading - 90) * Math.PI) / 180, half = (Math.min(this.look.fov, 90) * Math.PI) / 360;
      g.fillStyle = 'rgba(255,210,74,0.45)';
      g.beginPath(); g.moveTo(x, y); g.arc(x, y, 22, a - half, a + half); g.closePath(); g.fill();
      g.fillStyle = '#ffd24a';
      g.beginPath(); g.arc(x, y, 4, 0, 2 * Math.PI); g.fill();
    }
  }
}
