/** readers.las: LAS/LAZ (and COPC, read as LAZ) files in, streaming; LAZ chunks decoded on the kernel workers. */
import path from 'node:path';
import { z } from 'zod';
import { openPointFile, type PointChunk } from '@vantage/las';
import { fileOption } from '../options.ts';
import { defineNode } from '../registry.ts';
import type { StreamInfo } from '../types.ts';

export const lasReader = defineNode({
  type: 'readers.las',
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
          const emit = async (c: PointChunk) => {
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
          io.result({ points: start });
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
