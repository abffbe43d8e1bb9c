/** filters.hag: height above the ground points (class 2) of the input, from @vantage/classify. */
import { z } from 'zod';
import { HAG_CELL, heightAboveGround } from '@vantage/classify';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import type { StreamInfo } from '../types.ts';
import { unitsOf } from './filters.ground.ts';

const GROUND = 2;

export const hagFilter = defineNode({
  type: 'filters.hag',
  kind: 'filter',
  description:
    'Adds HeightAboveGround (f32, in the vertical coordinate unit): the height of every point over a ground surface ' +
    'made from the class-2 points of the input (mean height per cell, empty cells filled harmonically, bilinear ' +
    'between cells). Run filters.ground (or give ground classes) first. Independent of package size, worker count and point order.',
  options: z.object({
    cell: z.number().positive().default(HAG_CELL).describe('cell of the ground surface (m)'),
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
        const cap = info.pointCount;
        const X = new Int32Array(cap), Y = new Int32Array(cap), Z = new Int32Array(cap), ground = new Uint8Array(cap);
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        let total = 0, ng = 0;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            if (total + pkg.count > cap) throw new Error(`the input announced ${cap} points but carried more`);
            const cls = pkg.attributes.classification;
            if (!cls) throw new Error('the input has no classification attribute (run filters.ground first)');
            X.set(pkg.X, total); Y.set(pkg.Y, total); Z.set(pkg.Z, total);
            for (let i = 0; i < pkg.count; i++) if (cls[i] === GROUND) { ground[total + i] = 1; ng++; }
            spool.put(pkg);
            total += pkg.count;
          }
          if (total > 0 && ng === 0) throw new Error(`field classification has no ground points (class 2) among the ${total} input points: run filters.ground first`);
          io.report('measuring');
          const t0 = performance.now();
          const hag = total ? heightAboveGround(
            { x: X.subarray(0, total), y: Y.subarray(0, total), z: Z.subarray(0, total), scale: info.scale, offset: info.offset },
            ground.subarray(0, total), { unitXY: units.xy, unitZ: units.z, cell: o.cell },
          ).hag : new Float32Array(0);
          const ms = performance.now() - t0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            pkg.attributes.HeightAboveGround = hag.slice(pkg.start, pkg.start + pkg.count);
            await io.emit(pkg);
          }
          io.result({ points: total, groundPoints: ng, cell: o.cell, metresPerUnit: units.xy, verticalMetresPerUnit: units.z, computeMs: Math.round(ms), spilledBytes: spool.spilledBytes, ...(units.warning ? { warnings: [units.warning] } : {}) });
        } finally {
          spool.close();
        }
      },
    };
  },
});
