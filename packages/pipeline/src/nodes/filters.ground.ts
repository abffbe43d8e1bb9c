/** filters.ground: the ground filter of @vantage/classify (SMRF with terrain rescue) as a pipeline stage. */
import { z } from 'zod';
import { GROUND_DEFAULTS, groundFilter } from '@vantage/classify';
import { crsUnits } from '@vantage/store';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import type { StreamInfo } from '../types.ts';

const D = GROUND_DEFAULTS;

export const groundFilterNode = defineNode({
  type: 'filters.ground',
  kind: 'filter',
  description:
    'Classifies ground (2) and other points (1): SMRF (Pingel et al. 2013) on one raster over the whole input, ' +
    'with regions that rise without walls (ridges, embankments) given back to the ground. Lengths are metres, ' +
    'converted to the data by the CRS linear units (metres assumed without a CRS). Points of the kept classes ' +
    '(noise 7 and 18, water 9) keep their class and stay out of the ground surface; the input classification is ' +
    'copied to originalClassification when that attribute is not there yet. Results do not depend on package ' +
    'size, worker count or point order.',
  options: z.object({
    cell: z.number().positive().default(D.cell).describe('raster cell (m)'),
    window: z.number().positive().default(D.window).describe('largest opening radius (m): half the width of the largest building'),
    slope: z.number().positive().default(D.slope).describe('slope of the progressive test (rise over run): finds objects and convex terrain'),
    hardSlope: z.number().min(0).default(D.hardSlope).describe('steeper slope: regions without enough cells this steep are terrain (0 turns the rescue off)'),
    hardFraction: z.number().min(0).max(1).default(D.hardFraction).describe('least fraction of hard cells that keeps a region an object'),
    rescueRadius: z.number().positive().default(D.rescueRadius).describe('opening radius (m) standing for the ground on rescued regions'),
    threshold: z.number().min(0).default(D.threshold).describe('elevation threshold (m) of the final point test'),
    scalar: z.number().min(0).default(D.scalar).describe('multiplies the ground slope in the final point test (m per unit slope)'),
    keep: z.array(z.number().int().min(0).max(255)).default([7, 9, 18]).describe('classes left untouched and out of the ground surface'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: [],
  produces: ['classification', 'originalClassification'],
  create(o) {
    let info: StreamInfo;
    let hasClass = false, copyOriginal = false;
    return {
      open(inputs) {
        info = inputs.in;
        const dims = [...info.dimensions];
        hasClass = dims.some((d) => d.name === 'classification');
        copyOriginal = hasClass && !dims.some((d) => d.name === 'originalClassification');
        if (!hasClass) dims.push({ name: 'classification', type: 'u8' });
        if (copyOriginal) dims.push({ name: 'originalClassification', type: 'u8', description: 'classification before filters.ground' });
        return { out: { ...info, dimensions: dims } };
      },
      async run(io) {
        const units = unitsOf(info);
        const cap = info.pointCount;
        const X = new Int32Array(cap), Y = new Int32Array(cap), Z = new Int32Array(cap), keep = new Uint8Array(cap);
        const kept = new Uint8Array(256);
        for (const c of o.keep) kept[c] = 1;
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        let total = 0;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            if (total + pkg.count > cap) throw new Error(`the input announced ${cap} points but carried more`);
            X.set(pkg.X, total); Y.set(pkg.Y, total); Z.set(pkg.Z, total);
            const cls = pkg.attributes.classification;
            if (cls) for (let i = 0; i < pkg.count; i++) keep[total + i] = kept[cls[i] as number];
            spool.put(pkg);
            total += pkg.count;
          }
          io.report('filtering');
          const t0 = performance.now();
          const r = groundFilter(
            { x: X.subarray(0, total), y: Y.subarray(0, total), z: Z.subarray(0, total), scale: info.scale, offset: info.offset },
            { ...o, unitXY: units.xy, unitZ: units.z, exclude: keep.subarray(0, total) },
          );
          const ms = performance.now() - t0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const m = pkg.count, s = pkg.start;
            const old = pkg.attributes.classification as Uint8Array | undefined;
            if (copyOriginal && old) pkg.attributes.originalClassification = Uint8Array.from(old);
            const cls = old ?? new Uint8Array(m);
            for (let i = 0; i < m; i++) if (!keep[s + i]) cls[i] = r.ground[s + i] ? 2 : 1;
            pkg.attributes.classification = cls;
            await io.emit(pkg);
          }
          io.result({
            points: total, ground: r.stats.ground, kept: r.stats.points - countZero(keep, total), cell: o.cell, cells: r.stats.cells,
            objectCells: r.stats.objectCells, rescuedCells: r.stats.rescuedCells, lowCells: r.stats.lowCells,
            metresPerUnit: units.xy, verticalMetresPerUnit: units.z, computeMs: Math.round(ms), spilledBytes: spool.spilledBytes,
            ...(units.warning ? { warnings: [units.warning] } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});

function countZero(a: Uint8Array, n: number): number {
  let z = 0;
  for (let i = 0; i < n; i++) if (!a[i]) z++;
  return z;
}

/** Metres per horizontal and vertical unit of the stream, and a warning when the CRS did not say. */
export function unitsOf(info: StreamInfo): { xy: number; z: number; warning?: string } {
  const u = crsUnits(info.crs);
  const xy = u.horizontal.metres, zz = u.vertical.metres;
  if (!u.horizontal.known) return { xy, z: zz, warning: `${info.crs.source === 'none' ? 'no CRS' : 'the CRS states no linear unit'}: coordinates taken as metres` };
  return { xy, z: zz };
}
