/** filters.normals (PCA normals and eigen-features) and filters.voxel (PCL VoxelGrid centroids). */
import { z } from 'zod';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { TileGrid, defaultOrigin, guessKnnRadius, localXyz, runNeighbourhood } from '../spatial.ts';
import type { PointPackage, StreamInfo, Vec3 } from '../types.ts';

const Vec3Schema = z.tuple([z.number(), z.number(), z.number()]);
const NORMAL_DIMS = ['normalX', 'normalY', 'normalZ', 'curvature'] as const;
const FEATURE_DIMS = ['linearity', 'planarity', 'scattering', 'verticality'] as const;

export const normalsFilter = defineNode({
  type: 'filters.normals',
  kind: 'filter',
  description:
    'Normals and local eigen-features by PCA of the k nearest points (the point itself included, as PCL\'s setKSearch). ' +
    'Normals point towards the viewpoint (default: far above the data, so ground normals point up). ' +
    'Adds normalX/Y/Z and curvature (λ0/Σλ); with features, linearity (λ2-λ1)/λ2, planarity (λ1-λ0)/λ2, scattering λ0/λ2 and verticality 1-|nz| (λ2 ≥ λ1 ≥ λ0).',
  options: z.object({
    k: z.number().int().min(3).max(1024).default(10).describe('points in each neighbourhood, the point itself included'),
    viewpoint: Vec3Schema.optional().describe('orient normals towards this point (real coordinates); default: 10 km above the centre'),
    features: z.boolean().default(false).describe('also add linearity, planarity, scattering, verticality'),
    origin: Vec3Schema.optional().describe('local origin for the float32 kernels (default: rounded centre of the bounds)'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: [...NORMAL_DIMS, ...FEATURE_DIMS],
  create(o) {
    let info: StreamInfo;
    const dims = o.features ? [...NORMAL_DIMS, ...FEATURE_DIMS] : [...NORMAL_DIMS];
    return {
      open(inputs) {
        info = inputs.in;
        const have = new Set(info.dimensions.map((d) => d.name));
        return { out: { ...info, dimensions: [...info.dimensions, ...dims.filter((d) => !have.has(d)).map((name) => ({ name, type: 'f32' as const }))] } };
      },
      async run(io) {
        const origin: Vec3 = o.origin ?? defaultOrigin(info);
        const vpReal = o.viewpoint ?? [(info.min[0] + info.max[0]) / 2, (info.min[1] + info.max[1]) / 2, info.max[2] + 10_000];
        const viewpoint: Vec3 = [vpReal[0] - origin[0], vpReal[1] - origin[1], vpReal[2] - origin[2]];
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        const n = info.pointCount;
        const grid = new TileGrid(info, origin, Math.max(20_000, Math.min(250_000, Math.ceil(n / 16))));
        try {
          let total = 0;
          io.report('collecting');
          for await (const pkg of io.input()) {
            grid.add(localXyz(pkg, info, origin), pkg.start);
            spool.put(pkg);
            total += pkg.count;
          }
          if (total !== n) throw new Error(`the input announced ${n} points but carried ${total}`);
          const nrm = new Float32Array(3 * n), curv = new Float32Array(n), eig = o.features ? new Float32Array(3 * n) : null;
          const stats = await runNeighbourhood(io, grid, {
            op: 'normals', args: { k: o.k, viewpoint }, margin: 3 * guessKnnRadius(info, o.k),
            onResult: (idx, r) => {
              const a = r.normals, c = r.curvature, e = r.eigenvalues;
              for (let i = 0; i < idx.length; i++) {
                const j = idx[i];
                nrm[3 * j] = a[3 * i]; nrm[3 * j + 1] = a[3 * i + 1]; nrm[3 * j + 2] = a[3 * i + 2];
                curv[j] = c[i];
                if (eig) { eig[3 * j] = e[3 * i]; eig[3 * j + 1] = e[3 * i + 1]; eig[3 * j + 2] = e[3 * i + 2]; }
              }
            },
          });
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const m = pkg.count, s = pkg.start;
            const nx = new Float32Array(m), ny = new Float32Array(m), nz = new Float32Array(m);
            for (let i = 0; i < m; i++) { nx[i] = nrm[3 * (s + i)]; ny[i] = nrm[3 * (s + i) + 1]; nz[i] = nrm[3 * (s + i) + 2]; }
            Object.assign(pkg.attributes, { normalX: nx, normalY: ny, normalZ: nz, curvature: curv.slice(s, s + m) });
            if (eig) {
              const lin = new Float32Array(m), pla = new Float32Array(m), sca = new Float32Array(m), ver = new Float32Array(m);
              for (let i = 0; i < m; i++) {
                const l0 = Math.max(0, eig[3 * (s + i)]), l1 = Math.max(0, eig[3 * (s + i) + 1]), l2 = Math.max(0, eig[3 * (s + i) + 2]);
                if (l2 > 0) { lin[i] = (l2 - l1) / l2; pla[i] = (l1 - l0) / l2; sca[i] = l0 / l2; }
                ver[i] = 1 - Math.abs(nz[i]);
              }
              Object.assign(pkg.attributes, { linearity: lin, planarity: pla, scattering: sca, verticality: ver });
            }
            await io.emit(pkg);
          }
          io.result({ points: n, tiles: stats.tiles, recomputed: stats.retried });
        } finally {
          spool.close();
        }
      },
    };
  },
});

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
