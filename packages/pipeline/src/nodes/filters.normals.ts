/** filters.normals: PCA normals and eigen-features of the k nearest points, on the kernel workers. */
import { z } from 'zod';
import { Vec3Schema } from '../options.ts';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { TileGrid, defaultOrigin, guessKnnRadius, localXyz, runNeighbourhood } from '../spatial.ts';
import type { StreamInfo, Vec3 } from '../types.ts';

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
