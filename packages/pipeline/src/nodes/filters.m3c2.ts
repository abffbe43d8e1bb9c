/** filters.m3c2: M3C2 change between two epochs (Lague et al. 2013), per point of `before`, on the kernel workers. */
import { z } from 'zod';
import { TileLayout, TiledCloud, xyBounds, cylinderRadiusOf, registrationFromDistances, scalesOf, voxelCores, type TileOptions } from '@vantage/change';
import type { KernelArgs } from '../kernel-ops.ts';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { defaultOrigin } from '../spatial.ts';
import type { StreamInfo, Vec3 } from '../types.ts';
import { checkEpochs, collectEpochs } from './change-epochs.ts';

const Auto = (what: string, min = 0) =>
  z.union([z.literal('auto'), min > 0 ? z.number().min(min) : z.number().positive()]).default('auto').describe(`${what}; "auto" (default) derives it from the data`);

/** Before-points per tile: big enough that the halo (≥ the cylinder's reach) stays a small part of it. */
const POINTS_PER_TILE = 400_000;

export const m3c2Filter = defineNode({
  type: 'filters.m3c2',
  kind: 'filter',
  description:
    'M3C2 (Lague, Brodu & Leroux 2013) from epoch "before" to epoch "after": PCA normals of "before" at the normal radius, ' +
    'oriented up; an exact cylinder of the given radius and half-length along each normal; mean (or median) positions ' +
    'of both epochs in it; distance = after − before along the normal (positive where the surface rose); ' +
    'LoD95 = 1.96·(√(σ1²/n1 + σ2²/n2) + registration error); significant where |distance| > LoD95. ' +
    'Outputs every point of "before" with change_distance, change_lod95 (f32, NaN where undefined) and change_significant (0/1). ' +
    'Every scale defaults to "auto": spacing d of the sparser epoch, cylinder radius d·√(30/π) (~30 points), normal radius ' +
    'twice that, half-length the tallest object plus the radius, cores one per voxel of twice the radius (cylinders side by ' +
    'side; each point takes its voxel\'s core\'s result), registration error the robust spread (1.4826·MAD) of the distances over all cores.',
  options: z.object({
    cores: z.union([z.literal('auto'), z.literal('all'), z.number().positive()]).default('auto')
      .describe('"all": every point is a core; a number: one core per voxel of that side, whose result its points take; "auto" (default): voxels of twice the cylinder radius'),
    normalRadius: Auto('radius of the PCA normals (coordinate units)'),
    cylinderRadius: Auto('radius of the projection cylinder'),
    halfLength: Auto('half-length of the cylinder along the normal'),
    registrationError: z.union([z.literal('auto'), z.number().min(0)]).default('auto').describe('registration error added to the LoD95 (coordinate units); "auto" (default): 1.4826·MAD of the core distances'),
    statistic: z.enum(['mean', 'median']).default('mean').describe('mean (and standard deviation) or median (and IQR/1.349) of the positions in a cylinder'),
    minPointsForStats: z.number().int().min(2).default(5).describe('fewest points of each epoch in a cylinder for a LoD95 (else NaN, not significant)'),
  }).strict(),
  inputs: { before: 'points', after: 'points' },
  outputs: { out: 'points' },
  // The output is the points of "before": a layer of it is stored into the dataset "before" was read from.
  derivesFrom: 'before',
  requires: [],
  produces: ['change_distance', 'change_lod95', 'change_significant'],
  create(o, ctx) {
    let before: StreamInfo;
    let checked: ReturnType<typeof checkEpochs>;
    const node = `${ctx.nodeId} (filters.m3c2)`;
    return {
      open(inputs) {
        before = inputs.before;
        checked = checkEpochs(node, before, inputs.after);
        const have = new Set(before.dimensions.map((d) => d.name));
        const add = [
          { name: 'change_distance', type: 'f32' as const, description: 'M3C2 distance' },
          { name: 'change_lod95', type: 'f32' as const, description: 'M3C2 level of detection 95%' },
          { name: 'change_significant', type: 'u8' as const, description: 'M3C2 significant change' },
        ].filter((d) => !have.has(d.name));
        return { out: { ...before, dimensions: [...before.dimensions, ...add] } };
      },
      async run(io) {
        const origin: Vec3 = defaultOrigin(before);
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        try {
          io.report('collecting');
          const t0 = performance.now();
          const [e1, e2] = await collectEpochs(io, origin, spool);
          const n = e1.length / 3;
          const ms: Record<string, number> = { collect: performance.now() - t0 };
          let tp = performance.now();
          const lap = (k: string) => { const now = performance.now(); ms[k] = Math.round(now - tp); tp = now; };
          io.report('scales');
          // The epochs' measures and tile indexes on the kernel workers, one epoch each (the arrays are shared:
          // nothing is copied), while this thread makes the cores.
          const epoch = (xyz: Float64Array, args: Omit<KernelArgs<'changeEpoch'>, 'xyz'>) => io.kernels.run({ op: 'changeEpoch', args: { xyz, ...args } });
          const [p1, p2] = await Promise.all([epoch(e1, { spacing: true }), epoch(e2, { spacing: true })]);
          const d = Math.max(p1.spacing!, p2.spacing!), autoR = cylinderRadiusOf(d);
          const heights = Promise.all([epoch(e1, { heightCell: 4 * autoR }), epoch(e2, { heightCell: 4 * autoR })]);
          lap('scales');
          const pick = (v: number | 'auto', a: number) => (v === 'auto' ? a : v);
          const R = pick(o.cylinderRadius, autoR);
          // Cores: every point, or one per voxel (its lowest-index point); coreOf maps points to cores.
          // The automatic core spacing keeps its ratio to the cylinder radius when the radius is given.
          const ratio = scalesOf(d, 0).coreSpacing / autoR;
          const coreSpacing = o.cores === 'all' ? 0 : o.cores === 'auto' ? ratio * R : o.cores;
          const sub = coreSpacing ? voxelCores(e1, coreSpacing) : null;
          const coreXyz = sub ? gatherXyz(e1, sub.cores) : e1;
          const nCores = coreXyz.length / 3;
          const [h1, h2] = await heights;
          const auto = scalesOf(d, Math.max(h1.height!, h2.height!));
          const H = pick(o.halfLength, auto.halfLength), D = pick(o.normalRadius, auto.normalRadius);
          lap('cores');
          // Tiles over the cores; each gets every point of both epochs a cylinder or a normal sphere can reach.
          const halo = Math.max(D, H + R);
          // Over the points' own bounds (a header's may be stale).
          const [bx0, by0, bx1, by1] = xyBounds(e1);
          const layout = new TileLayout(bx0, by0, bx1, by1, n, POINTS_PER_TILE, 2 * halo);
          // Blocks of half the halo: a gather reads the neighbours' blocks within reach, not all their points.
          const fields = { x0: layout.x0, y0: layout.y0, nx: layout.nx, ny: layout.ny, w: layout.w, h: layout.h };
          const indexes = Promise.all([epoch(e1, { tiles: { layout: fields, blockSide: halo / 2 } }), epoch(e2, { tiles: { layout: fields, blockSide: halo / 2 } })]);
          const tcores = sub ? new TiledCloud(coreXyz, layout) : null;
          const [i1, i2] = await indexes;
          const s1 = i1.tiles!, s2 = i2.tiles!;
          const tc = tcores ?? TiledCloud.fromShared(s1);
          lap('tiles');
          const opts: TileOptions = { cylinderRadius: R, halfLength: H, normalRadius: D, statistic: o.statistic, minPointsForStats: o.minPointsForStats };
          const dist = new Float64Array(nCores), lod0 = new Float64Array(nCores);
          const tiles = Array.from({ length: layout.nx * layout.ny }, (_, t) => t).filter((t) => tc.own(t).length > 0)
            .sort((a, b) => tc.own(b).length - tc.own(a).length || a - b);
          let next = 0, done = 0;
          io.report('computing', 0);
          const lane = async () => {
            while (next < tiles.length) {
              await io.checkpoint();
              if (next >= tiles.length) break;
              const t = tiles[next++];
              const own = tc.own(t);
              const cores = sub ? gatherXyz(coreXyz, own) : undefined;
              // The worker gathers the tile and its halo from the shared epochs (this thread would be the
              // bottleneck of two workers). Without cores, a tile's cores are its own points of epoch 1.
              const r = await io.kernels.run({ op: 'm3c2', args: { epoch1: s1, epoch2: s2, tile: t, halo, cores, options: opts }, transfer: cores ? [cores.buffer as ArrayBuffer] : [] });
              for (let k = 0; k < own.length; k++) { dist[own[k]] = r.distance[k]; lod0[own[k]] = r.lod95[k]; }
              done += own.length;
              io.report('computing', done / nCores);
            }
          };
          await Promise.all(Array.from({ length: io.kernels.maxWorkers + 1 }, lane));
          lap('compute');
          const reg = o.registrationError === 'auto' ? registrationFromDistances(dist) : o.registrationError;
          // Per point, from its core: distance, LoD95 with the registration error, significance.
          const coreOf = sub?.coreOf;
          let significant = 0, rose = 0, fell = 0, undefinedCount = 0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const m = pkg.count;
            const d = new Float32Array(m), l = new Float32Array(m), s = new Uint8Array(m);
            for (let i = 0; i < m; i++) {
              const p = pkg.start + i, c = coreOf ? coreOf[p] : p;
              const dd = dist[c], ll = lod0[c] + 1.96 * reg;
              d[i] = dd; l[i] = ll;
              if (Math.abs(dd) > ll) { s[i] = 1; significant++; if (dd > 0) rose++; else fell++; }
              if (!Number.isFinite(dd)) undefinedCount++;
            }
            Object.assign(pkg.attributes, { change_distance: d, change_lod95: l, change_significant: s });
            await io.emit(pkg);
          }
          io.result({
            points: n, afterPoints: e2.length / 3, cores: nCores, tiles: tiles.length, ms: { ...ms, collect: Math.round(ms.collect) },
            parameters: { spacing: auto.spacing, normalRadius: D, cylinderRadius: R, halfLength: H, registrationError: reg, coreSpacing, statistic: o.statistic },
            units: { horizontal: checked.units.horizontal.name, vertical: checked.units.vertical.name },
            significant, rose, fell, noDistance: undefinedCount, spilledBytes: spool.spilledBytes,
            ...(checked.warnings.length ? { warnings: checked.warnings } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});

/** Interleaved xyz of the points `idx` of `xyz`. */
function gatherXyz(xyz: Float64Array, idx: ArrayLike<number>): Float64Array {
  const out = new Float64Array(3 * idx.length);
  for (let k = 0; k < idx.length; k++) {
    const p = idx[k];
    out[3 * k] = xyz[3 * p]; out[3 * k + 1] = xyz[3 * p + 1]; out[3 * k + 2] = xyz[3 * p + 2];
  }
  return out;
}

