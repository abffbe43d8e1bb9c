/** filters.hag: height above the ground points (class 2) of the input, from @vantage/classify. */
import { z } from 'zod';
import { HAG_CELL, HagRaster } from '@vantage/classify';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import type { StreamInfo } from '../types.ts';
import { coordsOf, rasterWarning, unitsOf } from './filters.ground.ts';

const GROUND = 2;

export const hagFilter = defineNode({
  type: 'filters.hag',
  kind: 'filter',
  description:
    'Adds HeightAboveGround (f32, in the vertical coordinate unit): the height of every point over a ground surface ' +
    'made from the class-2 points of the input (mean height per cell, empty cells filled harmonically, bilinear ' +
    'between cells). Run filters.ground (or give ground classes) first. Independent of package size, worker count and point order.',
  options: z.object({
    cell: z.number().positive().default(HAG_CELL).describe('finest cell of the ground surface (m); sparse ground gets a power-of-two multiple'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: ['classification'],
  produces: ['HeightAboveGround'],
  create(o) {
    let info: StreamInfo;
    return {
      open(inputs) {
        info = inputs.in;
        const dims = info.dimensions.filter((d) => d.name !== 'HeightAboveGround');
        dims.push({ name: 'HeightAboveGround', type: 'f32', description: 'height above ground' });
        return { out: { ...info, dimensions: dims } };
      },
      async run(io) {
        const units = unitsOf(info);
        // Streams like filters.ground: the ground points sum into the raster while the packages are spooled,
        // then every point is measured on replay.
        const raster = new HagRaster({ unitXY: units.xy, unitZ: units.z, cell: o.cell });
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        let total = 0;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            const cls = pkg.attributes.classification;
            if (!cls) throw new Error('the input has no classification attribute (run filters.ground first)');
            const ground = new Uint8Array(pkg.count);
            for (let i = 0; i < pkg.count; i++) ground[i] = cls[i] === GROUND ? 1 : 0;
            raster.add(coordsOf(pkg, info), ground);
            spool.put(pkg);
            total += pkg.count;
          }
          const ng = raster.groundPoints;
          if (total > 0 && ng === 0) throw new Error(`field classification has no ground points (class 2) among the ${total} input points: run filters.ground first`);
          io.report('measuring');
          const t0 = performance.now();
          const surface = total ? raster.surface() : null;
          const ms = performance.now() - t0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            pkg.attributes.HeightAboveGround = surface!.heights(coordsOf(pkg, info));
            await io.emit(pkg);
          }
          const rasterBytes = surface ? surface.rasterBytes : 0;
          const warnings = [units.warning, rasterWarning(rasterBytes, io.memoryBudget)].filter((w) => w !== undefined);
          io.result({
            points: total, groundPoints: ng, cell: surface ? surface.pieces.cell : o.cell, pieces: surface ? surface.pieces.pieces : 0, rasterBytes, metresPerUnit: units.xy, verticalMetresPerUnit: units.z,
            computeMs: Math.round(ms), spilledBytes: spool.spilledBytes, ...(warnings.length ? { warnings } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});
