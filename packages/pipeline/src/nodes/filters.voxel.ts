/** filters.voxel: PCL VoxelGrid centroids, voxels of each package found on the kernel workers. */
import { z } from 'zod';
import { Vec3Schema } from '../options.ts';
import { defineNode } from '../registry.ts';
import { defaultOrigin, localXyz } from '../spatial.ts';
import type { PointPackage, StreamInfo, Vec3 } from '../types.ts';

export const voxelFilter = defineNode({
  type: 'filters.voxel',
  kind: 'filter',
  description:
    'PCL VoxelGrid: one point per occupied voxel (index floor(p / leaf), origin 0 of the local frame), at the centroid ' +
    'of its points. Outputs X/Y/Z and voxelCount (points merged); other attributes are not carried.',
  options: z.object({
    leaf: z.union([z.number().positive(), Vec3Schema]).default(1).describe('voxel size (one number or x, y, z)'),
    origin: Vec3Schema.optional().describe('local origin (default: rounded centre of the bounds); voxels are aligned to it'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: ['voxelCount'],
  create(o) {
    let info: StreamInfo;
    let out: StreamInfo;
    const leaf: Vec3 = typeof o.leaf === 'number' ? [o.leaf, o.leaf, o.leaf] : o.leaf;
    return {
      open(inputs) {
        info = inputs.in;
        out = { ...info, dimensions: [{ name: 'voxelCount', type: 'u32', description: 'points in the voxel' }], header: undefined, pointFormat: 0, source: { kind: 'derived', from: 'filters.voxel' } };
        return { out };
      },
      async run(io) {
        const origin: Vec3 = o.origin ?? defaultOrigin(info);
        const lo = [0, 1, 2].map((a) => Math.floor((info.min[a] - origin[a]) / leaf[a]) - 1);
        const span = [0, 1, 2].map((a) => Math.floor((info.max[a] - origin[a]) / leaf[a]) + 2 - lo[a]);
        if (span[0] * span[1] * span[2] > 2 ** 52) throw new Error(`leaf ${leaf.join(' x ')} makes too many voxels over these bounds`);
        const slot = new Map<number, number>();
        let keys = new Int32Array(3 * 65536), sums = new Float64Array(3 * 65536), counts = new Uint32Array(65536);
        let m = 0;
        for await (const pkg of io.input()) {
          const r = await io.kernels.run({ op: 'voxel', args: { xyz: localXyz(pkg, info, origin), leaf } });
          for (let v = 0; v < r.counts.length; v++) {
            const ix = r.keys[3 * v], iy = r.keys[3 * v + 1], iz = r.keys[3 * v + 2];
            const key = ((iz - lo[2]) * span[1] + (iy - lo[1])) * span[0] + (ix - lo[0]);
            let s = slot.get(key);
            if (s === undefined) {
              if (m === counts.length) {
                const grow = <T extends Int32Array | Float64Array | Uint32Array>(a: T, f: number): T => { const b = new (a.constructor as new (n: number) => T)(a.length * 2); b.set(a); void f; return b; };
                keys = grow(keys, 3); sums = grow(sums, 3); counts = grow(counts, 1);
              }
              s = m++;
              slot.set(key, s);
              keys[3 * s] = ix; keys[3 * s + 1] = iy; keys[3 * s + 2] = iz;
            }
            sums[3 * s] += r.sums[3 * v]; sums[3 * s + 1] += r.sums[3 * v + 1]; sums[3 * s + 2] += r.sums[3 * v + 2];
            counts[s] += r.counts[v];
          }
        }
        // PCL's output order: by voxel index (z slowest, then y, then x).
        const order = [...slot.entries()].sort((a, b) => a[0] - b[0]).map((e) => e[1]);
        out.pointCount = m;
        const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
        let seq = 0;
        for (let b = 0; b < m; b += io.maxPackagePoints) {
          const c = Math.min(io.maxPackagePoints, m - b);
          const pkg: PointPackage = { seq: seq++, start: b, count: c, X: new Int32Array(c), Y: new Int32Array(c), Z: new Int32Array(c), attributes: { voxelCount: new Uint32Array(c) } };
          for (let i = 0; i < c; i++) {
            const s = order[b + i], k = counts[s];
            pkg.X[i] = Math.round((sums[3 * s] / k + origin[0] - ox) / sx);
            pkg.Y[i] = Math.round((sums[3 * s + 1] / k + origin[1] - oy) / sy);
            pkg.Z[i] = Math.round((sums[3 * s + 2] / k + origin[2] - oz) / sz);
            (pkg.attributes.voxelCount as Uint32Array)[i] = k;
          }
          await io.emit(pkg);
        }
        io.result({ voxels: m });
      },
    };
  },
});
