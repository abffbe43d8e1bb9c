/** readers.las: LAS/LAZ (and COPC, read as LAZ) files in, streaming; LAZ chunks decoded on the kernel workers. */
import path from 'node:path';
import { z } from 'zod';
import { boundsWarnings, openPointFile, type PointChunk } from '@vantage/las';
import { fileOption } from '../options.ts';
import { defineNode } from '../registry.ts';
import type { StreamInfo } from '../types.ts';

export const lasReader = defineNode({
  type: 'readers.las',
  // A plan written for files runs on stored datasets: settings of readers.dataset's options switch the node (applySettings).
  twin: 'readers.dataset',
  kind: 'reader',
  description: 'Reads a LAS or LAZ file (1.0-1.4, point formats 0-10, COPC as LAZ), streaming, in packages of at most the run\'s package size.',
  options: z.object({
    path: fileOption('input', z.string({ error: 'path is required: the LAS/LAZ file to read (e.g. --set read.path=in.laz)' }).min(1, 'path must name a LAS/LAZ file').describe('LAS or LAZ file to read')),
  }).strict(),
  inputs: {},
  outputs: { out: 'points' },
  requires: [],
  produces: ['X', 'Y', 'Z'],
  async estimatePoints(o) {
    return (await fileStream(path.resolve(o.path))).pointCount;
  },
  create(o) {
    const file = path.resolve(o.path);
    return {
      async open() {
        return { out: await fileStream(file) };
      },
      async run(io) {
        const r = await openPointFile(file);
        try {
          let seq = 0, start = 0;
          const seen = new SeenBounds();
          const emit = async (c: PointChunk) => {
            seen.add(c);
            for (let s = 0; s < c.count; s += io.maxPackagePoints) {
              const part = c.count <= io.maxPackagePoints ? c : sliceChunk(c, s, Math.min(c.count, s + io.maxPackagePoints));
              await io.emit({ ...part, seq: seq++, start });
              start += part.count;
            }
            io.report('reading', start / Math.max(1, r.header.pointCount));
          };
          const chunks = r.lazChunks;
          if (chunks && chunks.length > 1 && io.kernels.maxWorkers > 1) {
            // LAZ decoding is the slow part of reading: chunk groups go to the kernel workers, in order.
            const groups: [number, number][] = [];
            for (let a = 0; a < chunks.length;) {
              let b = a + 1, pts = chunks[a].points;
              // Small decode tasks keep both workers busy from the start and the consumers fed early.
              while (b < chunks.length && pts + chunks[b].points <= Math.min(io.maxPackagePoints, 100_000)) pts += chunks[b++].points;
              groups.push([a, b]);
              a = b;
            }
            const ahead: Promise<PointChunk>[] = [];
            let next = 0;
            const fill = () => {
              while (next < groups.length && ahead.length < 2 * io.kernels.maxWorkers) {
                const job = io.kernels.run({ op: 'lazDecode', args: { file, range: groups[next++] } });
                job.catch(() => undefined); // awaited in order below; when one fails, those behind it are abandoned
                ahead.push(job);
              }
            };
            fill();
            while (ahead.length) {
              const c = await ahead.shift()!;
              fill();
              await emit(c);
            }
          } else {
            for await (const c of r.chunks({ maxPoints: io.maxPackagePoints })) await emit(c);
          }
          if (start !== r.header.pointCount) throw new Error(`${file}: read ${start} points, the header says ${r.header.pointCount}`);
          // Stale header bounds, counts that lie, …: the file is read all the same, and the run says so.
          // A sequential read has noted the bounds already (the same message): a Set keeps one of each.
          const warnings = [...new Set([...r.warnings, ...(start ? boundsWarnings(r.header, seen.real(r.header)) : [])])];
          io.result({ points: start, ...(warnings.length ? { warnings } : {}) });
        } finally {
          await r.close();
        }
      },
    };
  },
});

/** The stream a LAS/LAZ file makes, from its header. */
async function fileStream(file: string): Promise<StreamInfo> {
  const r = await openPointFile(file);
  const h = r.header;
  await r.close();
  return {
    pointCount: h.pointCount, scale: h.scale, offset: h.offset, min: h.min, max: h.max,
    dimensions: h.dimensions, pointFormat: h.pointFormat, crs: h.crs, header: h, source: { kind: 'file', path: file },
  };
}

function sliceChunk(c: PointChunk, a: number, b: number): PointChunk {
  const attributes: PointChunk['attributes'] = {};
  for (const [k, v] of Object.entries(c.attributes)) attributes[k] = v.subarray(a, b) as never;
  return { count: b - a, X: c.X.subarray(a, b), Y: c.Y.subarray(a, b), Z: c.Z.subarray(a, b), attributes };
}

/** Integer-grid bounds of the points read (the workers decode LAZ, so the reader's own tracking sees none). */
class SeenBounds {
  private readonly min = [Infinity, Infinity, Infinity];
  private readonly max = [-Infinity, -Infinity, -Infinity];
  add(c: PointChunk): void {
    const cols = [c.X, c.Y, c.Z];
    for (let k = 0; k < 3; k++) {
      const a = cols[k]!;
      let lo = this.min[k]!, hi = this.max[k]!;
      for (let i = 0; i < c.count; i++) { const v = a[i]!; if (v < lo) lo = v; if (v > hi) hi = v; }
      this.min[k] = lo; this.max[k] = hi;
    }
  }
  real(h: { scale: [number, number, number]; offset: [number, number, number] }): { min: [number, number, number]; max: [number, number, number] } {
    const at = (v: number[], k: number) => v[k]! * h.scale[k]! + h.offset[k]!;
    const a: [number, number, number] = [at(this.min, 0), at(this.min, 1), at(this.min, 2)];
    const b: [number, number, number] = [at(this.max, 0), at(this.max, 1), at(this.max, 2)];
    // A negative scale flips an axis: min and max are the smaller and larger of the two ends.
    return { min: [Math.min(a[0], b[0]), Math.min(a[1], b[1]), Math.min(a[2], b[2])], max: [Math.max(a[0], b[0]), Math.max(a[1], b[1]), Math.max(a[2], b[2])] };
  }
}
