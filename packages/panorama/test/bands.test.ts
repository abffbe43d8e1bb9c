/**
 * The raster threads' bands: ODS splits into its eyes; equirect into bands of about equal work (a sample of the
 * points' rows and splat sizes), always whole rows covering the image once.
 */
import { describe, expect, it } from 'vitest';
import { balancedBands, bands, type RasterBatch } from '../src/workers.ts';

const frame = (projection: 'equirect' | 'ods' | 'cube', width: number, height: number) => ({
  view: { projection, width, height, position: [0, 0, 0] as [number, number, number], heading: 0, ipd: 0.064 },
  background: [0, 0, 0] as [number, number, number], shape: 'round' as const, size: 1, edl: null,
});

/** n points at elevation `el` (degrees) all around, 10 m away. */
function ring(n: number, el: number, spacing = 0.01): RasterBatch {
  const positions = new Float32Array(n * 3);
  const e = (el * Math.PI) / 180;
  for (let i = 0; i < n; i++) {
    const a = (2 * Math.PI * i) / n;
    positions.set([10 * Math.cos(e) * Math.cos(a), 10 * Math.cos(e) * Math.sin(a), 10 * Math.sin(e)], 3 * i);
  }
  return { positions, colors: new Uint32Array(n).fill(0xff0000ff), origin: [0, 0, 0], spacing, idBase: 0 };
}

const covers = (bs: { y0: number; y1: number }[], H: number) => {
  expect(bs[0].y0).toBe(0);
  expect(bs[bs.length - 1].y1).toBe(H);
  bs.forEach((b, i) => { expect(b.y1).toBeGreaterThan(b.y0); if (i) expect(b.y0).toBe(bs[i - 1].y1); });
};

describe('raster bands', () => {
  it('ODS: one eye per thread; cube: the face rows', () => {
    expect(balancedBands(frame('ods', 800, 800), [ring(1000, 30)], 2)).toEqual([{ y0: 0, y1: 400 }, { y0: 400, y1: 800 }]);
    expect(balancedBands(frame('cube', 600, 400), [ring(1000, 30)], 2)).toEqual(bands(400, 2));
  });

  it('equirect: cuts where the work is (points above the horizon: both bands above it)', () => {
    const H = 512;
    const bs = balancedBands(frame('equirect', 1024, H), [ring(5000, 20), ring(5000, 40)], 2);
    covers(bs, H);
    // Rows of 40° and 20°: 142 and 199; the cut between them, far above the middle row.
    expect(bs[0].y1).toBeGreaterThan(142);
    expect(bs[0].y1).toBeLessThanOrEqual(200);
    // Equal points, the lower ring's splats 4× as wide: the cut moves to it.
    const wide = balancedBands(frame('equirect', 1024, H), [ring(5000, 20, 0.4), ring(5000, 40, 0.01)], 2);
    expect(wide[0].y1).toBeGreaterThan(199);
  });

  it('equirect: whole rows for any number of threads, and the halves when nothing is drawn', () => {
    for (const n of [1, 3, 4, 7]) covers(balancedBands(frame('equirect', 512, 256), [ring(3000, -10), ring(100, 60)], n), 256);
    expect(balancedBands(frame('equirect', 512, 256), [], 2)).toEqual(bands(256, 2));
    const hidden = { ...ring(100, 10), colors: new Uint32Array(100) };
    expect(balancedBands(frame('equirect', 512, 256), [hidden], 2)).toEqual(bands(256, 2));
  });
});
