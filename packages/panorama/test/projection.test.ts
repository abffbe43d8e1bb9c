import { describe, expect, it } from 'vitest';
import {
  checkView,
  cubeFaceAxes,
  directionOf,
  directionToPixel,
  eyeOfRow,
  eyeRows,
  pixelAngle,
  pixelRay,
  projectPoint,
  wrapDegrees,
  type PanoramaView,
} from '../src/projection.ts';
import { rng } from '../../../tests/random.ts';

const POS: [number, number, number] = [652000.25, 5400100.5, 312.75];
const view = (v: Partial<PanoramaView> = {}): PanoramaView => ({ projection: 'equirect', width: 2048, height: 1024, position: POS, heading: 0, ipd: 0.064, ...v });
/** The point at compass azimuth az, elevation el (degrees) and horizontal distance d from POS. */
const at = (az: number, el: number, d: number): [number, number, number] => {
  const a = (az * Math.PI) / 180;
  return [POS[0] + d * Math.sin(a), POS[1] + d * Math.cos(a), POS[2] + d * Math.tan((el * Math.PI) / 180)];
};
const close = (got: number, want: number, tol = 1e-6) => expect(Math.abs(got - want), `${got} vs ${want}`).toBeLessThanOrEqual(tol);

describe('mono equirect', () => {
  it('puts the heading at the image centre, east a quarter to the right, the horizon on the middle row', () => {
    const v = view();
    const [n] = projectPoint(v, at(0, 0, 10));
    close(n!.x, 1024), close(n!.y, 512), close(n!.depth, 10), expect(n!.eye).toBe('mono');
    const [e] = projectPoint(v, at(90, 0, 10));
    close(e!.x, 1536), close(e!.y, 512);
    const [up] = projectPoint(v, at(0, 45, 10));
    close(up!.x, 1024), close(up!.y, 256), close(up!.depth, Math.SQRT2 * 10, 1e-6);
    const [down] = projectPoint(v, at(-90, -30, 7));
    close(down!.x, 512), close(down!.y, (0.5 + 30 / 180) * 1024);
  });

  it('turns with the heading and keeps any aspect ratio', () => {
    const v = view({ heading: 90, width: 1000, height: 300 });
    const [e] = projectPoint(v, at(90, 0, 5));
    close(e!.x, 500), close(e!.y, 150);
    const [n] = projectPoint(v, at(0, 0, 5));
    close(n!.x, 250); // north is 90° to the left of an east heading
  });

  it('wraps around at ±180° (the left edge is behind)', () => {
    const v = view({ heading: 30 });
    const [behind] = projectPoint(v, at(210, 0, 10));
    // Relative azimuth ±180 is the left/right edge (one column: x in [0, W), never W itself).
    expect(behind!.x).toBeGreaterThanOrEqual(0), expect(behind!.x).toBeLessThan(2048);
    close(Math.min(behind!.x, 2048 - behind!.x), 0, 1e-6);
    const [justRight] = projectPoint(v, at(209.9, 0, 10));
    close(justRight!.x, (179.9 / 360 + 0.5) * 2048, 1e-6);
    const [justLeft] = projectPoint(v, at(210.1, 0, 10));
    close(justLeft!.x, (-179.9 / 360 + 0.5) * 2048, 1e-6);
    expect(wrapDegrees(180)).toBe(-180);
    expect(wrapDegrees(-180)).toBe(-180);
    expect(wrapDegrees(540.5)).toBeCloseTo(-179.5, 12);
    expect(wrapDegrees(-190)).toBeCloseTo(170, 12);
  });

  it('draws nothing at the position itself', () => {
    expect(projectPoint(view(), POS)).toEqual([]);
  });
});

describe('ods', () => {
  const ods = (v: Partial<PanoramaView> = {}) => view({ projection: 'ods', width: 2360, height: 3200, ...v });

  it('puts a point in both eyes on the tangent rays (left eye on top)', () => {
    const v = ods({ heading: 0 }), r = 0.032, d = 10;
    const [L, R] = projectPoint(v, at(0, 0, d));
    expect(L!.eye).toBe('left'), expect(R!.eye).toBe('right');
    // From the left eye (west of the centre when looking north) a point due north of the centre is a
    // little to the right: compass azimuth +asin(r/d); from the right eye a little to the left.
    const g = (Math.asin(r / d) * 180) / Math.PI;
    close(L!.x, (g / 360 + 0.5) * 2360, 1e-6), close(L!.y, 800);
    close(R!.x, (-g / 360 + 0.5) * 2360, 1e-6), close(R!.y, 2400);
    close(L!.depth, Math.sqrt(d * d - r * r)), close(R!.depth, L!.depth, 0);
    // Elevation from the eye: atan2(z, sqrt(d² − r²)).
    const [L2, R2] = projectPoint(v, at(0, 30, d));
    const el = (Math.atan2(d * Math.tan(Math.PI / 6), Math.sqrt(d * d - r * r)) * 180) / Math.PI;
    close(L2!.y, (0.5 - el / 180) * 1600, 1e-6), close(R2!.y, 1600 + (0.5 - el / 180) * 1600, 1e-6);
  });

  it('turns the disparity with the heading (a point east, heading east)', () => {
    const v = ods({ heading: 90, ipd: 0.1 });
    const [L, R] = projectPoint(v, at(90, 0, 2));
    const g = (Math.asin(0.05 / 2) * 180) / Math.PI;
    close(L!.x, (g / 360 + 0.5) * 2360, 1e-6), close(R!.x, (-g / 360 + 0.5) * 2360, 1e-6);
  });

  it('IPD 0 makes both eyes the mono equirect of each half', () => {
    const rand = rng(5);
    const v = ods({ ipd: 0, heading: 17 }), mono = view({ width: 2360, height: 1600, heading: 17 });
    for (let i = 0; i < 200; i++) {
      const p: [number, number, number] = [POS[0] + (rand() - 0.5) * 200, POS[1] + (rand() - 0.5) * 200, POS[2] + (rand() - 0.5) * 50];
      const [L, R] = projectPoint(v, p), [M] = projectPoint(mono, p);
      expect(L!.x).toBe(R!.x), expect(L!.y + 1600).toBe(R!.y);
      close(L!.x, M!.x, 1e-9), close(L!.y, M!.y, 1e-9), close(L!.depth, M!.depth, 1e-9);
    }
  });

  it('draws nothing inside the viewing circle', () => {
    const v = ods({ ipd: 0.064 });
    expect(projectPoint(v, [POS[0] + 0.03, POS[1], POS[2] + 5])).toEqual([]);
    expect(projectPoint(v, [POS[0] + 0.033, POS[1], POS[2] + 5])).toHaveLength(2);
  });

  it('knows its eyes: rows and the eye of a row', () => {
    const v = ods();
    expect(eyeRows(v, 'left')).toEqual([0, 1600]), expect(eyeRows(v, 'right')).toEqual([1600, 3200]);
    expect(eyeOfRow(v, 1599.5)).toBe('left'), expect(eyeOfRow(v, 1600)).toBe('right');
    expect(eyeRows(view(), 'mono')).toEqual([0, 1024]);
  });

  it('directionToPixel agrees with projectPoint for a far point seen from either eye', () => {
    const v = ods({ heading: 250 });
    const p = at(123, 12, 1e6);
    const [L, R] = projectPoint(v, p);
    const dir: [number, number, number] = [p[0] - POS[0], p[1] - POS[1], p[2] - POS[2]];
    const l = directionToPixel(v, dir, 'left'), r = directionToPixel(v, dir, 'right');
    close(l.x, L!.x, 1e-3), close(l.y, L!.y, 1e-3), close(r.x, R!.x, 1e-3), close(r.y, R!.y, 1e-3);
  });
});

describe('cube', () => {
  const F = 512;
  const cube = (heading = 0) => view({ projection: 'cube', width: 3 * F, height: 2 * F, heading });
  const centres: [string, [number, number]][] = [
    ['front', [0.5 * F, 0.5 * F]],
    ['right', [1.5 * F, 0.5 * F]],
    ['back', [2.5 * F, 0.5 * F]],
    ['left', [0.5 * F, 1.5 * F]],
    ['up', [1.5 * F, 1.5 * F]],
    ['down', [2.5 * F, 1.5 * F]],
  ];

  it.each([0, 37, 270])('puts each face look direction at its face centre (heading %i)', (heading) => {
    const axes = cubeFaceAxes(heading);
    centres.forEach(([, [cx, cy]], i) => {
      const l = axes[i]!.look;
      const [p] = projectPoint(cube(heading), [POS[0] + 5 * l[0], POS[1] + 5 * l[1], POS[2] + 5 * l[2]]);
      close(p!.x, cx, 1e-6), close(p!.y, cy, 1e-6), close(p!.depth, 5, 1e-6);
    });
  });

  it('lays each face out with its image-right and image-up axes', () => {
    const h = 0; // f = north, r = east, u = up
    // Front: east is image-right, up is image-up.
    const [a] = projectPoint(cube(h), [POS[0] + 0.5 * 10, POS[1] + 10, POS[2] + 0.25 * 10]);
    close(a!.x, ((0.5 + 1) / 2) * F, 1e-9), close(a!.y, ((1 - 0.25) / 2) * F, 1e-9);
    // Right face (looks east): image-right is south.
    const [b] = projectPoint(cube(h), [POS[0] + 10, POS[1] - 0.5 * 10, POS[2]]);
    close(b!.x, F + ((0.5 + 1) / 2) * F, 1e-9), close(b!.y, 0.5 * F, 1e-9);
    // Back face (looks south): image-right is west.
    const [c] = projectPoint(cube(h), [POS[0] - 0.5 * 10, POS[1] - 10, POS[2]]);
    close(c!.x, 2 * F + ((0.5 + 1) / 2) * F, 1e-9);
    // Left face (looks west): image-right is north.
    const [d] = projectPoint(cube(h), [POS[0] - 10, POS[1] + 0.5 * 10, POS[2]]);
    close(d!.x, ((0.5 + 1) / 2) * F, 1e-9), close(d!.y, 1.5 * F, 1e-9);
    // Up face: image-right east, image-up south (its bottom edge meets the front face's top edge).
    const [e] = projectPoint(cube(h), [POS[0] + 0.5 * 10, POS[1] + 0.9 * 10, POS[2] + 10]);
    close(e!.x, F + ((0.5 + 1) / 2) * F, 1e-9), close(e!.y, F + ((1 + 0.9) / 2) * F, 1e-9);
    // Down face: image-right east, image-up north (its top edge meets the front face's bottom edge).
    const [g] = projectPoint(cube(h), [POS[0] + 0.5 * 10, POS[1] + 0.9 * 10, POS[2] - 10]);
    close(g!.x, 2 * F + ((0.5 + 1) / 2) * F, 1e-9), close(g!.y, F + ((1 - 0.9) / 2) * F, 1e-9);
  });

  it('breaks ties by face order (front before right, up before down is moot; front before up)', () => {
    const [p] = projectPoint(cube(0), [POS[0] + 10, POS[1] + 10, POS[2]]); // front and right tie
    close(p!.x, F, 1e-9); // the front face's right edge
    const [q] = projectPoint(cube(0), [POS[0], POS[1] + 10, POS[2] + 10]); // front and up tie
    close(q!.y, 0, 1e-9); // the front face's top edge
  });
});

describe('pixelRay', () => {
  it.each(['equirect', 'ods', 'cube'] as const)('inverts projectPoint (%s)', (projection) => {
    const rand = rng(projection.length);
    const v = view({ projection, heading: 211.5, ...(projection === 'cube' ? { width: 1536, height: 1024 } : projection === 'ods' ? { width: 2360, height: 3200, ipd: 0.3 } : {}) });
    for (let i = 0; i < 300; i++) {
      const p: [number, number, number] = [POS[0] + (rand() - 0.5) * 40, POS[1] + (rand() - 0.5) * 40, POS[2] + (rand() - 0.5) * 20];
      for (const q of projectPoint(v, p)) {
        const { origin, direction } = pixelRay(v, q.x, q.y);
        close(Math.hypot(...direction), 1, 1e-12);
        for (let k = 0; k < 3; k++) close(origin[k]! + direction[k]! * q.depth, p[k]!, 1e-6);
        if (projection === 'ods') close(Math.hypot(origin[0] - POS[0], origin[1] - POS[1]), 0.15, 1e-9), close(origin[2], POS[2], 0);
      }
    }
  });

  it('gives the view direction at the centre of an equirect image', () => {
    const { direction } = pixelRay(view({ heading: 90 }), 1024, 512);
    const want = directionOf(90, 0);
    for (let k = 0; k < 3; k++) close(direction[k]!, want[k]!, 1e-12);
  });
});

describe('pixelAngle and checkView', () => {
  it('is the finest axis (equirect, ods per eye) or the cube face centre', () => {
    close(pixelAngle(view({ width: 2048, height: 1024 })), Math.PI / 1024, 1e-15);
    close(pixelAngle(view({ width: 4096, height: 1024 })), Math.PI / 2048, 1e-15);
    close(pixelAngle(view({ projection: 'ods', width: 2360, height: 3200 })), Math.PI / 1600, 1e-15);
    close(pixelAngle(view({ projection: 'cube', width: 1536, height: 1024 })), 2 / 512, 1e-15);
  });

  it('refuses inconsistent sizes with the field named', () => {
    expect(() => checkView(view({ projection: 'ods', height: 1023 }))).toThrow(/height .*even/);
    expect(() => checkView(view({ projection: 'cube', width: 1000, height: 500 }))).toThrow(/cube/);
    expect(() => checkView(view({ width: 0 }))).toThrow(/width/);
    expect(() => checkView(view({ heading: NaN }))).toThrow(/heading/);
  });
});
