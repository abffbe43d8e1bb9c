/**
 * filters.objects: building / vegetation classes of the points above the ground (packages/classify,
 * objects.ts), with the eigen-features of the candidates computed exactly on the kernel workers.
 */
import { z } from 'zod';
import { FEATURE_SCALES, classifyObjects, noiseClass, selectScales, type ScaleResults } from '@vantage/classify';
import { crsUnits } from '@vantage/store';
import { defineNode } from '../registry.ts';
import { PackageSpool } from '../spool.ts';
import { TileGrid, defaultOrigin, guessKnnRadius, runNeighbourhood } from '../spatial.ts';
import type { StreamInfo, Vec3 } from '../types.ts';

/** Classes the node leaves as they are: ground, noise and water (see objectCandidates). */
const isKept = (c: number): boolean => c === 2 || c === 7 || c === 9 || c === 18;

export const objectsFilter = defineNode({
  type: 'filters.objects',
  kind: 'filter',
  description:
    'Classifies the points above the ground (every class but 2 ground, 7/18 noise and 9 water): ' +
    '6 building (large planar roof segments ≥ 2 m above ground that pulses do not pass through, their ridges, ' +
    'edges and façades), 1 other (low flat objects such as cars), 3/4/5 low/medium/high vegetation (below 2 m, ' +
    '2-5 m, above 5 m). Noise (7) more than 2 m above the ground becomes high noise (18); below stays low noise ' +
    '(7: multipath lies under the surface). Eigen-features at the k (10, 20, 40 nearest) of least eigen-entropy, return numbers ' +
    'where present, region growing of planar segments. Needs HeightAboveGround (filters.hag) and ' +
    'classification (filters.ground); one automatic configuration, lengths in metres converted by the CRS units.',
  options: z.object({}).strict(),
  inputs: { in: 'points' },
  outputs: { out: 'points' },
  requires: ['HeightAboveGround', 'classification'],
  produces: ['classification'],
  create() {
    let info: StreamInfo;
    return {
      open(inputs) {
        info = inputs.in;
        return { out: { ...info } };
      },
      async run(io) {
        const units = crsUnits(info.crs);
        const hm = units.horizontal.metres;
        // Heights in the horizontal unit, so that 3-D neighbourhoods are not squashed (feet over metres).
        const zf = units.vertical.metres / hm;
        const origin: Vec3 = defaultOrigin(info);
        const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset, [gx, gy, gz] = origin;
        const spool = new PackageSpool(io.tmpDir, Math.floor(io.memoryBudget * 0.4));
        const idx = new Grow(Uint32Array), pos = new Grow(Float32Array), hag = new Grow(Float32Array);
        const rnG = new Grow(Uint8Array), nrG = new Grow(Uint8Array);
        let total = 0, hasReturns = true;
        try {
          io.report('collecting');
          for await (const pkg of io.input()) {
            if (pkg.start !== total) throw new Error(`packages out of order: expected a package starting at point ${total}, got ${pkg.start}`);
            const a = pkg.attributes;
            const cls = a.classification, h = a.HeightAboveGround;
            if (!cls || !h) throw new Error(`the input has no ${cls ? 'HeightAboveGround' : 'classification'} attribute (run filters.ground and filters.hag first)`);
            const rn = a.returnNumber, nr = a.numberOfReturns;
            if (!rn || !nr) hasReturns = false;
            for (let i = 0; i < pkg.count; i++) {
              if (isKept(cls[i] as number)) continue;
              idx.push(pkg.start + i);
              // World coordinate first, then minus the origin (as localXyz), heights scaled to the XY unit.
              pos.push(pkg.X[i] * sx + ox - gx); pos.push(pkg.Y[i] * sy + oy - gy); pos.push((pkg.Z[i] * sz + oz - gz) * zf);
              hag.push((h[i] as number) * zf);
              rnG.push(rn ? (rn[i] as number) : 1); nrG.push(nr ? (nr[i] as number) : 1);
            }
            spool.put(pkg);
            total += pkg.count;
          }
          if (total !== info.pointCount) throw new Error(`the input announced ${info.pointCount} points but carried ${total}`);
          const cand = idx.take(), xyz = pos.take();
          const m = cand.length;
          let classes: Uint8Array = new Uint8Array(0);
          let stats: Record<string, number> = { candidates: 0 };
          const t0 = performance.now();
          let t1 = t0;
          if (m > 0) {
            // The grid's tiles depend only on the candidates (not on packages or workers): exact, repeatable kNN.
            const cinfo: StreamInfo = { ...info, pointCount: m };
            const grid = new TileGrid(cinfo, origin, Math.max(20_000, Math.min(250_000, Math.ceil(m / 16))));
            grid.add(xyz, 0);
            const S = FEATURE_SCALES.length, kMax = FEATURE_SCALES[S - 1];
            const r: ScaleResults = { eigenvalues: new Float32Array(3 * m * S), normals: new Float32Array(3 * m * S), kthAll: new Float32Array(m * S) };
            io.report('features');
            await runNeighbourhood(io, grid, {
              op: 'eigenScales', args: { ks: [...FEATURE_SCALES] }, margin: 3 * guessKnnRadius(cinfo, kMax),
              onResult: (ix, res) => {
                const e = res.eigenvalues, nv = res.normals, ka = res.kthAll;
                for (let t = 0; t < ix.length; t++) {
                  const j = ix[t];
                  r.eigenvalues.set(e.subarray(3 * S * t, 3 * S * (t + 1)), 3 * S * j);
                  r.normals.set(nv.subarray(3 * S * t, 3 * S * (t + 1)), 3 * S * j);
                  r.kthAll.set(ka.subarray(S * t, S * (t + 1)), S * j);
                }
              },
            });
            io.report('segmenting');
            t1 = performance.now();
            const res = classifyObjects({
              xyz, hag: hag.take(), features: selectScales(r), metresPerUnit: hm,
              ...(hasReturns ? { returnNumber: rnG.take(), numberOfReturns: nrG.take() } : {}),
            });
            classes = res.classes;
            stats = res.stats;
          }
          const timing = { featuresMs: Math.round(t1 - t0), classifyMs: Math.round(performance.now() - t1) };
          io.report('emitting');
          let j = 0, highNoise = 0;
          for (const pkg of spool.replay()) {
            await io.checkpoint();
            const cls = pkg.attributes.classification!, h = pkg.attributes.HeightAboveGround!;
            const end = pkg.start + pkg.count;
            for (; j < m && cand[j] < end; j++) cls[cand[j] - pkg.start] = classes[j];
            // Noise: above the ground high (18), below it low (7): a per-point rule, so any package size gives the same.
            for (let i = 0; i < pkg.count; i++) {
              const c = cls[i] as number;
              if (c === 7) { const nc = noiseClass(c, (h[i] as number) * units.vertical.metres); if (nc !== c) { cls[i] = nc; highNoise++; } }
            }
            await io.emit(pkg);
          }
          io.result({ points: total, ...stats, highNoise, ...timing, metresPerUnit: hm, unitsKnown: units.horizontal.known, returns: hasReturns, spilledBytes: spool.spilledBytes });
        } finally {
          spool.close();
        }
      },
    };
  },
});

type Arr = Uint32Array | Float32Array | Uint8Array;

/** An append-only typed array (doubling chunks), for per-candidate columns of unknown length. */
class Grow<T extends Arr> {
  private buf: T;
  private n = 0;
  constructor(private readonly make: new (n: number) => T) {
    this.buf = new make(1024);
  }
  push(v: number): void {
    if (this.n === this.buf.length) {
      const b = new this.make(this.buf.length * 2);
      b.set(this.buf as never);
      this.buf = b;
    }
    this.buf[this.n++] = v;
  }
  take(): T {
    return this.buf.slice(0, this.n) as T;
  }
}
