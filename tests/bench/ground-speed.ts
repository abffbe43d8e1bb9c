/**
 * Ground-filter throughput on a generated scene (for bench:accuracy and bench:analyses):
 * `groundThroughput(points)` generates the scene, runs groundFilter once to warm up on a small copy,
 * then times it on all the points (noise and water kept out, as filters.ground does).
 */
import { groundFilter } from '@vantage/classify';
import { describeScene, generateScene } from '@vantage/scene';

export interface GroundThroughput { points: number; cells: number; ms: number; pointsPerSecond: number; ground: number }

export async function groundThroughput(points: number, seed = 1): Promise<GroundThroughput> {
  const info = describeScene({ points, seed });
  const x = new Int32Array(points), y = new Int32Array(points), z = new Int32Array(points), ex = new Uint8Array(points);
  let o = 0;
  for (const c of generateScene({ points, seed })) {
    x.set(c.X, o); y.set(c.Y, o); z.set(c.Z, o);
    const cls = c.attributes.classification as Uint8Array;
    for (let i = 0; i < c.count; i++) ex[o + i] = cls[i] === 7 || cls[i] === 9 || cls[i] === 18 ? 1 : 0;
    o += c.count;
  }
  const coords = { x, y, z, scale: info.scale, offset: info.offset };
  const warm = Math.min(points, 50_000);
  groundFilter({ ...coords, x: x.subarray(0, warm), y: y.subarray(0, warm), z: z.subarray(0, warm) }, { exclude: ex.subarray(0, warm) });
  const t0 = performance.now();
  const r = groundFilter(coords, { exclude: ex });
  const ms = performance.now() - t0;
  return { points, cells: r.stats.cells, ms, pointsPerSecond: points / (ms / 1000), ground: r.stats.ground };
}
