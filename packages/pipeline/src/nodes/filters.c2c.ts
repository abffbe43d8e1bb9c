/** filters.c2c: cloud-to-cloud distance from each point of `before` to epoch `after` (exact nearest neighbour). */
import { z } from 'zod';
import { buildGrid, nearest, normalsAt, pointSpacing, POINTS_PER_CYLINDER } from '@vantage/change';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { defaultOrigin } from '../spatial.ts';
import type { StreamInfo, Vec3 } from '../types.ts';
import { checkEpochs, collectEpochs } from './change-epochs.ts';

export const c2cFilter = defineNode({
  type: 'filters.c2c',
  kind: 'filter',
  description:
    'Cloud-to-cloud distance of every point of "before" to epoch "after": the exact nearest neighbour (Euclidean, unsigned, ' +
    'as CloudCompare\'s C2C), or with model "plane" the signed distance to the plane through that neighbour whose normal is ' +
    'fitted (PCA) to the "after" points within the radius of it (normal oriented up: positive where "after" lies above). Adds c2c_distance (f32).',
  options: z.object({
    model: z.enum(['none', 'plane']).default('none').describe('none: distance to the nearest point; plane: to a local plane through the nearest point\'s neighbours'),
    radius: z.union([z.literal('auto'), z.number().positive()]).default('auto')
      .describe('plane: neighbourhood radius of the plane fit; "auto" (default): d·√(30/π) for the spacing d of "after" (~30 points)'),
  }).strict(),
  inputs: { before: 'points', after: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: ['c2c_distance'],
  create(o, ctx) {
    let before: StreamInfo;
    let checked: ReturnType<typeof checkEpochs>;
    return {
      open(inputs) {
        before = inputs.before;
        checked = checkEpochs(`${ctx.nodeId} (filters.c2c)`, before, inputs.after);
        const have = new Set(before.dimensions.map((d) => d.name));
        const add = have.has('c2c_distance') ? [] : [{ name: 'c2c_distance', type: 'f32' as const, description: 'cloud-to-cloud distance' }];
        return { out: { ...before, dimensions: [...before.dimensions, ...add] } };
      },
      async run(io) {
        const origin: Vec3 = defaultOrigin(before);
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        try {
          io.report('collecting');
          const [e1, e2] = await collectEpochs(io, origin, spool);
          const t0 = performance.now();
          const n = e1.length / 3;
          const grid = buildGrid(e2);
          const out = new Float64Array(n);
          const d2 = new Float64Array(1);
          const near = new Int32Array(n);
          io.report('computing');
          for (let i = 0; i < n; i++) {
            if ((i & 0xffff) === 0) { await io.checkpoint(); io.report('computing', i / n); }
            near[i] = nearest(grid, e1[3 * i], e1[3 * i + 1], e1[3 * i + 2], d2);
            out[i] = Math.sqrt(d2[0]);
          }
          let radius = 0;
          if (o.model === 'plane') {
            radius = o.radius === 'auto' ? pointSpacing(e2) * Math.sqrt(POINTS_PER_CYLINDER / Math.PI) : o.radius;
            // The plane of the nearest point's neighbourhood: its normal and centroid, then the signed offset.
            const at = new Float64Array(3 * n);
            for (let i = 0; i < n; i++) at.set(e2.subarray(3 * near[i], 3 * near[i] + 3), 3 * i);
            const nrm = normalsAt(e2, at, { radius, grid });
            for (let i = 0; i < n; i++) {
              const j = near[i];
              const nx = nrm[3 * i], ny = nrm[3 * i + 1], nz = nrm[3 * i + 2];
              // Too few neighbours for a plane: the point distance stands.
              if (!Number.isFinite(nx)) continue;
              out[i] = (e2[3 * j] - e1[3 * i]) * nx + (e2[3 * j + 1] - e1[3 * i + 1]) * ny + (e2[3 * j + 2] - e1[3 * i + 2]) * nz;
            }
          }
          const computeMs = performance.now() - t0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            pkg.attributes.c2c_distance = Float32Array.from(out.subarray(pkg.start, pkg.start + pkg.count));
            await io.emit(pkg);
          }
          io.result({
            points: n, afterPoints: e2.length / 3, model: o.model, ...(o.model === 'plane' ? { radius } : {}), computeMs: Math.round(computeMs),
            ...(checked.warnings.length ? { warnings: checked.warnings } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});
