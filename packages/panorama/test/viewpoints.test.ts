/**
 * Viewpoints stand on the ground where they are, on a slope too (the ground is taken from the sample points
 * nearest to the viewpoint, not from a whole grid cell, whose low percentile is the foot of the slope).
 */
import { describe, expect, it } from 'vitest';
import type { NodeRecord } from '@vantage/store';
import { findViewpoints } from '../src/viewpoints.ts';
import type { DatasetHandle, NodeData } from '../src/cache.ts';

// A plane rising 0.3 m per metre eastwards over 200 × 200 m, 40 000 sample points in the root (a double of
// the node cache: findViewpoints reads the coarse nodes through `nodeOf`).
const SLOPE = 0.3, N = 40_000;
function slopeScene() {
  let s = 9;
  const rnd = () => { s = (s * 1664525 + 1013904223) >>> 0; return s / 2 ** 32; };
  const centre: [number, number, number] = [1000, 2000, 30];
  const positions = new Float32Array(N * 3);
  for (let i = 0; i < N; i++) {
    const x = rnd() * 200 - 100, y = rnd() * 200 - 100;
    positions.set([x, y, SLOPE * x], 3 * i);
  }
  const root: NodeRecord = { key: 'r', level: 0, numPoints: N, byteOffset: 0, byteSize: 1, min: [900, 1900, 0], max: [1100, 2100, 60], spacing: 1, geometricError: 1, childMask: 0 };
  const meta = { id: 'slope', min: root.min, max: root.max };
  const handle = { meta, nodes: new Map([['r', root]]) } as unknown as DatasetHandle;
  const data = { count: N, centre, positions } as unknown as NodeData;
  const ground = (x: number) => centre[2] + SLOPE * (x - centre[0]);
  return { ds: [{ meta, layers: [] }] as never, handle, data, ground };
}

describe('viewpoints', () => {
  it('stand at eye height over the ground where they are, on a slope', async () => {
    const { ds, handle, data, ground } = slopeScene();
    const find = (opts: object) => findViewpoints(ds, [null], opts, async () => handle, async () => data);
    const [at] = await find({ at: [1010, 2000] });
    // The 5th percentile of the nearest 32 points (radius about 3 m here): within a metre of the plane.
    expect(Math.abs(at.ground - ground(1010))).toBeLessThan(1);
    expect(at.position[2]).toBeCloseTo(at.ground + 1.7, 6);
    const grid = await find({ spacing: 50 });
    expect(grid.length).toBe(16);
    for (const v of grid) expect(Math.abs(v.ground - ground(v.position[0])), `at ${v.position}`).toBeLessThan(1);
    expect(await find({ at: [9000, 2000] })).toEqual([]);
  });
});
