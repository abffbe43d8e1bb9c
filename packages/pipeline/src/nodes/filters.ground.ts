/** filters.ground: the ground filter of @vantage/classify (SMRF with terrain rescue) as a pipeline stage. */
import { z } from 'zod';
import { GROUND_DEFAULTS, GroundRaster, type Coordinates } from '@vantage/classify';
import { crsUnits } from '@vantage/store';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import type { PointPackage, StreamInfo } from '../types.ts';

const D = GROUND_DEFAULTS;

export const groundFilterNode = defineNode({
  type: 'filters.ground',
  kind: 'filter',
  description:
    'Classifies ground (2) and other points (1): SMRF (Pingel et al. 2013) on one raster over the whole input ' +
    '(streamed: memory is the raster\'s, not the points\'), low points under vegetation kept as ground, ' +
    'with regions that rise without walls (ridges, embankments) given back to the ground. Lengths are metres, ' +
    'converted to the data by the CRS linear units (metres assumed without a CRS). Points of the kept classes ' +
    '(noise 7 and 18, water 9) keep their class and stay out of the ground surface; the input classification is ' +
    'copied to originalClassification when that attribute is not there yet. Results do not depend on package ' +
    'size, worker count or point order.',
  options: z.object({
    cell: z.number().positive().default(D.cell).describe('finest raster cell (m); much sparser data (point spacing over 8 cells) get a power-of-two multiple'),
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
        const kept = new Uint8Array(256);
        for (const c of o.keep) kept[c] = 1;
        // Kept classes stay out of the surface and keep their class: flags per package, from its own classes.
        const keepOf = (pkg: PointPackage) => {
          const f = new Uint8Array(pkg.count), cls = pkg.attributes.classification;
          if (cls) for (let i = 0; i < pkg.count; i++) f[i] = kept[cls[i] as number];
          return f;
        };
        // Streams: the raster of cell minima grows while the packages are spooled (to disk beyond half the
        // budget); each point is then classified on replay against the finished surface.
        const raster = new GroundRaster({ ...o, unitXY: units.xy, unitZ: units.z });
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.5));
        let total = 0, nkept = 0;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            const keep = keepOf(pkg);
            for (let i = 0; i < pkg.count; i++) nkept += keep[i];
            raster.add(coordsOf(pkg, info), keep);
            spool.put(pkg);
            total += pkg.count;
          }
          io.report('filtering');
          const t0 = performance.now();
          const surface = raster.surface();
          const ms = performance.now() - t0;
          io.report('emitting');
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const keep = keepOf(pkg);
            const ground = surface.classify(coordsOf(pkg, info), keep);
            const old = pkg.attributes.classification as Uint8Array | undefined;
            if (copyOriginal && old) pkg.attributes.originalClassification = Uint8Array.from(old);
            const cls = old ?? new Uint8Array(pkg.count);
            for (let i = 0; i < pkg.count; i++) if (!keep[i]) cls[i] = ground[i] ? 2 : 1;
            pkg.attributes.classification = cls;
            await io.emit(pkg);
          }
          const st = surface.stats;
          const rasterBytes = st.rasterBytes;
          const warnings = [units.warning, rasterWarning(rasterBytes, io.memoryBudget)].filter((w) => w !== undefined);
          io.result({
            points: total, ground: st.ground, kept: nkept, cell: st.cell, cells: st.cells, pieces: st.pieces,
            objectCells: st.objectCells, rescuedCells: st.rescuedCells, lowCells: st.lowCells, coveredCells: st.coveredCells, rasterBytes,
            metresPerUnit: units.xy, verticalMetresPerUnit: units.z, computeMs: Math.round(ms), spilledBytes: spool.spilledBytes,
            ...(warnings.length ? { warnings } : {}),
          });
        } finally {
          spool.close();
        }
      },
    };
  },
});

/** The package's coordinates on the stream's integer grid, for @vantage/classify. */
export function coordsOf(pkg: PointPackage, info: StreamInfo): Coordinates {
  return { x: pkg.X, y: pkg.Y, z: pkg.Z, scale: info.scale, offset: info.offset };
}

/**
 * The raster is the one part of these nodes that the budget cannot spill (SMRF needs the whole surface at
 * once): say so when it took more than the node's share of the memory budget.
 */
export function rasterWarning(bytes: number, budget: number): string | undefined {
  const mib = (b: number) => `${Math.ceil(b / 2 ** 20)} MiB`;
  return bytes > budget ? `the raster took about ${mib(bytes)}, more than this node's share of the memory budget (${mib(budget)})` : undefined;
}

/** Metres per horizontal and vertical unit of the stream, and a warning when the CRS did not say. */
export function unitsOf(info: StreamInfo): { xy: number; z: number; warning?: string } {
  const u = crsUnits(info.crs);
  const xy = u.horizontal.metres, zz = u.vertical.metres;
  if (!u.horizontal.known) return { xy, z: zz, warning: `${info.crs.source === 'none' ? 'no CRS' : 'the CRS states no linear unit'}: coordinates taken as metres` };
  return { xy, z: zz };
}
