/** filters.outliers: PCL's statistical and radius outlier removal, exact, on kernel workers. */
import { z } from 'zod';
import { SorStatistics } from '@vantage/wasm-kernels';
import { Vec3Schema } from '../options.ts';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { TileGrid, defaultOrigin, guessKnnRadius, localXyz, runNeighbourhood } from '../spatial.ts';
import type { PointPackage, StreamInfo, Vec3 } from '../types.ts';

export const outliersFilter = defineNode({
  type: 'filters.outliers',
  kind: 'filter',
  description:
    'Marks (or drops) outliers. statistical: PCL StatisticalOutlierRemoval - mean distance to the k nearest neighbours ' +
    '(excluding the point), outlier above mean + multiplier x sample standard deviation of those means. radius: PCL ' +
    'RadiusOutlierRemoval - outlier with fewer than minNeighbors other points within radius. Results equal PCL\'s on ' +
    'the same float32 coordinates (relative to origin), whatever the package size or thread count.',
  options: z.object({
    method: z.enum(['statistical', 'radius']).default('statistical').describe('statistical (PCL SOR) or radius (PCL ROR)'),
    k: z.number().int().min(1).max(1024).default(8).describe('statistical: neighbours per point (PCL meanK)'),
    multiplier: z.number().min(0).default(2).describe('statistical: standard deviations above the mean (PCL stddevMulThresh)'),
    radius: z.number().positive().default(1).describe('radius: search radius in coordinate units'),
    minNeighbors: z.number().int().min(0).default(2).describe('radius: fewest other points within radius for an inlier'),
    action: z.enum(['classify', 'flag', 'drop']).default('classify').describe('classify: set class; flag: add attribute "outlier" (1/0); drop: remove outliers'),
    class: z.number().int().min(0).max(255).default(7).describe('class given to outliers (7 low noise; 18 high noise needs PDRF 6+)'),
    distances: z.boolean().default(false).describe('add the per-point statistic as an attribute (meanDistance or neighbours)'),
    origin: Vec3Schema.optional().describe('local origin subtracted before the float32 kernels (default: rounded centre of the bounds)'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: ['classification', 'outlier', 'meanDistance', 'neighbours'],
  create(o) {
    let info: StreamInfo;
    let out: StreamInfo;
    const statName = o.method === 'statistical' ? 'meanDistance' : 'neighbours';
    return {
      open(inputs) {
        info = inputs.in;
        if (o.action === 'classify' && info.pointFormat <= 5 && o.class > 31) throw new Error(`class ${o.class} does not fit point format ${info.pointFormat} (classes 0-31); use a PDRF 6+ input or class 7`);
        const dims = [...info.dimensions];
        if (o.action === 'flag' && !dims.some((d) => d.name === 'outlier')) dims.push({ name: 'outlier', type: 'u8', description: 'outlier flag' });
        if (o.distances && !dims.some((d) => d.name === statName)) dims.push({ name: statName, type: o.method === 'statistical' ? 'f32' : 'u32', description: o.method === 'statistical' ? 'SOR mean kNN distance' : 'neighbours within radius' });
        // Only the classify action rewrites classification (the engine would count it for every action).
        const rewritten = [...new Set([...(info.rewritten ?? []), ...(o.action === 'classify' ? ['classification'] : [])])];
        out = { ...info, dimensions: dims, pointCount: info.pointCount, rewritten };
        return { out };
      },
      async run(io) {
        const origin: Vec3 = o.origin ?? defaultOrigin(info);
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.6));
        const n = info.pointCount;
        // Independent of the worker count, so that even ties at the k-th neighbour resolve the same way.
        const target = Math.max(20_000, Math.min(250_000, Math.ceil(n / 16)));
        const grid = new TileGrid(info, origin, target);
        let total = 0;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            grid.add(localXyz(pkg, info, origin), pkg.start);
            spool.put(pkg);
            total += pkg.count;
          }
          if (total !== n) throw new Error(`the input announced ${n} points but carried ${total}`);
          const stat = o.method === 'statistical' ? new Float32Array(n) : new Uint32Array(n);
          const t0 = performance.now();
          const info2 = o.method === 'statistical'
            ? await runNeighbourhood(io, grid, {
              op: 'knnMean', args: { k: o.k }, margin: 3 * guessKnnRadius(info, o.k),
              onResult: (idx, r) => { const m = r.mean; for (let i = 0; i < idx.length; i++) stat[idx[i]] = m[i]; },
            })
            : await runNeighbourhood(io, grid, {
              op: 'radiusCount', args: { radius: o.radius, cap: o.distances ? 0xffffffff : o.minNeighbors }, fixedMargin: o.radius,
              onResult: (idx, r) => { const c = r.counts; for (let i = 0; i < idx.length; i++) stat[idx[i]] = c[i]; },
            });
          const computeMs = performance.now() - t0;
          let isOutlier: (v: number) => boolean;
          const summary: Record<string, unknown> = { method: o.method, points: n, tiles: info2.tiles, recomputed: info2.retried, computeMs: Math.round(computeMs) };
          if (o.method === 'statistical') {
            const s = new SorStatistics();
            s.add(stat as Float32Array);
            const t = s.threshold(o.multiplier);
            Object.assign(summary, { mean: t.mean, stddev: t.stddev, threshold: t.threshold });
            isOutlier = (v) => v > t.threshold;
          } else {
            isOutlier = (v) => v < o.minNeighbors;
          }
          io.report('emitting');
          let outliers = 0, seq = 0, emitted = 0;
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const flags = new Uint8Array(pkg.count);
            for (let i = 0; i < pkg.count; i++) if (isOutlier(stat[pkg.start + i])) { flags[i] = 1; outliers++; }
            if (o.distances) pkg.attributes[statName] = stat.slice(pkg.start, pkg.start + pkg.count);
            let res: PointPackage = pkg;
            if (o.action === 'classify') {
              const c = pkg.attributes.classification;
              if (!c) throw new Error('the input has no classification attribute');
              for (let i = 0; i < pkg.count; i++) if (flags[i]) c[i] = o.class;
            } else if (o.action === 'flag') {
              pkg.attributes.outlier = flags;
            } else {
              res = keep(pkg, flags);
            }
            res.seq = seq++;
            res.start = emitted;
            emitted += res.count;
            if (res.count) await io.emit(res);
          }
          if (o.action === 'drop') out.pointCount = emitted;
          io.result({ ...summary, outliers, kept: n - outliers, spilledBytes: spool.spilledBytes });
        } finally {
          spool.close();
        }
      },
    };
  },
});

/** A copy of the package without the flagged points. */
export function keep(p: PointPackage, drop: Uint8Array): PointPackage {
  let m = 0;
  for (let i = 0; i < p.count; i++) if (!drop[i]) m++;
  const sel = new Uint32Array(m);
  for (let i = 0, j = 0; i < p.count; i++) if (!drop[i]) sel[j++] = i;
  const pick = <T extends { length: number; [i: number]: unknown }>(a: T, make: (n: number) => T): T => {
    const r = make(m);
    for (let j = 0; j < m; j++) r[j] = a[sel[j]];
    return r;
  };
  const attributes: PointPackage['attributes'] = {};
  for (const [k, a] of Object.entries(p.attributes)) attributes[k] = pick(a as never, (n) => new (a.constructor as new (n: number) => never)(n));
  return { seq: p.seq, start: p.start, count: m, X: pick(p.X, (n) => new Int32Array(n)), Y: pick(p.Y, (n) => new Int32Array(n)), Z: pick(p.Z, (n) => new Int32Array(n)), attributes };
}
