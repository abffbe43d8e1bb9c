/** filters.c2c: cloud-to-cloud distance from each point of `before` to epoch `after` (exact nearest neighbour). */
import { z } from 'zod';
import { TileLayout, TiledCloud, xyBounds, buildGrid, nearest, normalsAt, pointSpacing, POINTS_PER_CYLINDER, type PointGrid } from '@vantage/change';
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
  // The output is the points of "before" (see filters.m3c2).
  derivesFrom: 'before',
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
          // Tiles of the before points on the kernel workers, each against the after points within a halo
          // of a few spacings; a point whose nearest neighbour is farther than the halo's edge could have a
          // nearer one outside it, and is searched again over all of "after".
          const spacing = pointSpacing(e2);
          const halo = 4 * (spacing > 0 ? spacing : 1);
          const [bx0, by0, bx1, by1] = xyBounds(e1);
          const layout = new TileLayout(bx0, by0, bx1, by1, n, 100_000, 4 * halo);
          const t1 = new TiledCloud(e1, layout), t2 = new TiledCloud(e2, layout);
          const out = new Float64Array(n);
          const near = new Int32Array(n);
          const unsure: number[] = [];
          const tiles = Array.from({ length: layout.nx * layout.ny }, (_, t) => t).filter((t) => t1.own(t).length > 0);
          let next = 0, done = 0;
          io.report('computing', 0);
          const lane = async () => {
            while (next < tiles.length) {
              await io.checkpoint();
              if (next >= tiles.length) break;
              const t = tiles[next++];
              const own = t1.own(t), ref = t2.gather(t, halo);
              const query = new Float64Array(3 * own.length);
              for (let k = 0; k < own.length; k++) query.set(e1.subarray(3 * own[k], 3 * own[k] + 3), 3 * k);
              const refIdx = ref.idx;
              const r = await io.kernels.run({ op: 'c2c', args: { reference: ref.xyz, query }, transfer: [ref.xyz.buffer as ArrayBuffer, query.buffer as ArrayBuffer] });
              const [x0, y0, x1, y1] = layout.rect(t);
              for (let k = 0; k < own.length; k++) {
                const p = own[k], qx = e1[3 * p], qy = e1[3 * p + 1];
                // Distance to the edge of what was gathered: nothing outside it is nearer.
                const edge = Math.min(qx - (x0 - halo), x1 + halo - qx, qy - (y0 - halo), y1 + halo - qy);
                const d2 = r.distance2[k];
                if (r.nearest[k] < 0 || !(d2 <= edge * edge)) { unsure.push(p); continue; }
                near[p] = refIdx[r.nearest[k]];
                out[p] = Math.sqrt(d2);
              }
              done += own.length;
              io.report('computing', done / n);
            }
          };
          await Promise.all(Array.from({ length: io.kernels.maxWorkers + 1 }, lane));
          let grid: PointGrid | undefined;
          const global = () => (grid ??= buildGrid(e2));
          const d2 = new Float64Array(1);
          for (const p of unsure) {
            near[p] = nearest(global(), e1[3 * p], e1[3 * p + 1], e1[3 * p + 2], d2);
            out[p] = Math.sqrt(d2[0]);
          }
          let radius = 0;
          if (o.model === 'plane') {
            radius = o.radius === 'auto' ? pointSpacing(e2) * Math.sqrt(POINTS_PER_CYLINDER / Math.PI) : o.radius;
            // The plane of the nearest point's neighbourhood: its normal and centroid, then the signed offset.
            const at = new Float64Array(3 * n);
            for (let i = 0; i < n; i++) at.set(e2.subarray(3 * near[i], 3 * near[i] + 3), 3 * i);
            const nrm = normalsAt(e2, at, { radius, grid: global() });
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
            points: n, afterPoints: e2.length / 3, model: o.model, tiles: tiles.length, researched: unsure.length, ...(o.model === 'plane' ? { radius } : {}), computeMs: Math.round(computeMs),
            ...(checked.warnings.length ? { warnings: checked.warnings } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});
