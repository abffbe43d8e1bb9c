/** readers.las and writers.las: LAS/LAZ (and COPC, read as LAZ) files in and out. */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { createPointWriter, openPointFile, type DimensionInfo, type ExtraByteDescriptor, type PointChunk, type PointWriter } from '@vantage/las';
import { fileOption } from '../options.ts';
import { defineNode } from '../registry.ts';
import type { StreamInfo, Vec3 } from '../types.ts';
import { processAlive } from '@vantage/store';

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

const STANDARD = new Set(['intensity', 'returnNumber', 'numberOfReturns', 'scanDirectionFlag', 'edgeOfFlightLine', 'classification', 'synthetic', 'keyPoint', 'withheld', 'overlap', 'scannerChannel', 'scanAngle', 'userData', 'pointSourceId', 'gpsTime', 'red', 'green', 'blue', 'nir', 'wavePacketIndex', 'waveformOffset', 'waveformSize', 'returnPointLocation', 'xt', 'yt', 'zt']);
const EB_TYPE: Record<DimensionInfo['type'], number> = { u8: 1, i8: 2, u16: 3, i16: 4, u32: 5, i32: 6, u64: 7, i64: 8, f32: 9, f64: 10 };

const LAZ_CHUNK_POINTS = 50_000;

export const lasWriter = defineNode({
  type: 'writers.las',
  kind: 'writer',
  description: 'Writes the points to a LAS or LAZ file (by extension), keeping the input\'s point format, scale, offset, CRS and VLRs; attributes added by the plan become extra bytes. The file appears atomically when the whole run succeeded.',
  options: z.object({
    path: fileOption('output', z.string({ error: 'path is required: the LAS/LAZ file to write (e.g. --set write.path=out.las)' }).min(1, 'path must name the output file').describe('output file; .laz compresses')),
    compress: z.boolean().optional().describe('force LAZ (true) or LAS (false) regardless of the extension'),
    pointFormat: z.number().int().min(0).max(10).optional().describe('point data record format (default: the input\'s)'),
    extraDims: z.union([z.literal('all'), z.literal('none'), z.array(z.string())]).default('all').describe('attributes beyond the point format to store as extra bytes'),
  }).strict(),
  inputs: { in: 'points' },
  outputs: {},
  requires: [],
  produces: [],
  create(o) {
    const file = path.resolve(o.path);
    let writer: PointWriter | null = null;
    let info: StreamInfo;
    return {
      open(inputs) {
        info = inputs.in;
        const dir = path.dirname(file);
        if (!fs.existsSync(dir)) throw new Error(`the folder of ${file} does not exist`);
        removeDeadTemporaries(file);
        return {};
      },
      async run(io) {
        const pf = o.pointFormat ?? info.pointFormat;
        const srcExtra: ExtraByteDescriptor[] = info.header?.extraBytes ?? [];
        const srcNames = new Set(srcExtra.map((d) => d.name));
        const added = info.dimensions.filter((d) => !STANDARD.has(d.name) && !srcNames.has(d.name) && !d.extra)
          .filter((d) => o.extraDims === 'all' || (Array.isArray(o.extraDims) && o.extraDims.includes(d.name)));
        const extraBytes = o.extraDims === 'none' ? [] : [
          ...srcExtra,
          ...added.map((d): ExtraByteDescriptor => ({ name: d.name.slice(0, 32), dataType: EB_TYPE[d.type], description: (d.description ?? '').slice(0, 32), scale: d.scale, offset: d.offset })),
        ];
        const h = info.header;
        writer = await createPointWriter(file, {
          pointFormat: pf,
          version: pf <= 3 && (!h || h.versionMinor <= 2) ? '1.2' : '1.4',
          scale: info.scale as Vec3, offset: info.offset as Vec3,
          extraBytes, crs: info.crs.source === 'none' ? undefined : info.crs,
          vlrs: h ? [...h.vlrs, ...h.evlrs] : undefined,
          compress: o.compress,
          systemIdentifier: h?.systemIdentifier, generatingSoftware: 'Vantage pipeline',
          globalEncoding: h ? h.globalEncoding & 1 : 0, fileSourceId: h?.fileSourceId,
          creationDay: h?.creationDay, creationYear: h?.creationYear,
          // LAZ chunks are independent: they are compressed on the kernel workers, written in order.
          lazChunkSize: LAZ_CHUNK_POINTS,
          lazInflight: 2 * io.kernels.maxWorkers,
          compressChunk: async (records, count) => {
            const r = await io.kernels.run({
              op: 'lazCompress', transfer: [records.buffer as ArrayBuffer],
              args: { pointFormat: pf, recordLength: writer!.layout.recordLength, chunkSize: LAZ_CHUNK_POINTS, records, count },
            });
            return r.chunk;
          },
        });
        // Records are encoded on the kernel workers, several packages at once, and written in order.
        let points = 0;
        const inflight: Promise<{ records: Uint8Array; count: number }>[] = [];
        const writeOldest = async () => {
          const r = await inflight.shift()!;
          await writer!.writeRecords(r.records, r.count);
          points += r.count;
          io.report('writing', points / Math.max(1, info.pointCount));
        };
        for await (const pkg of io.input()) {
          const chunk = { count: pkg.count, X: pkg.X, Y: pkg.Y, Z: pkg.Z, attributes: pkg.attributes };
          const views = [chunk.X, chunk.Y, chunk.Z, ...Object.values(chunk.attributes)] as ArrayBufferView[];
          // Only whole buffers move (a view of a larger buffer is copied by the structured clone).
          const transfer = [...new Set(views.filter((v) => v.byteOffset === 0 && v.byteLength === v.buffer.byteLength).map((v) => v.buffer as ArrayBuffer))];
          const job = io.kernels.run({ op: 'lasEncode', args: { layout: writer.layout, chunk }, transfer })
            .then((r) => ({ records: r.records, count: pkg.count }));
          job.catch(() => undefined); // awaited in order by writeOldest
          inflight.push(job);
          if (inflight.length >= 2 * io.kernels.maxWorkers) await writeOldest();
        }
        while (inflight.length) await writeOldest();
        await writer.drain(); // while this node still holds its kernel workers
        io.result({ path: file, points });
      },
      async commit() {
        await writer?.close();
        writer = null;
      },
      async abort() {
        await writer?.abort();
        writer = null;
      },
    };
  },
});

/** Scratch files `<file>.tmp-<pid>` of writers whose process died (crash, kill) before publishing. */
function removeDeadTemporaries(file: string): void {
  const dir = path.dirname(file), base = `${path.basename(file)}.tmp-`;
  for (const f of fs.readdirSync(dir)) {
    if (!f.startsWith(base)) continue;
    const pid = Number(f.slice(base.length));
    if (!Number.isInteger(pid) || pid === process.pid) continue;
    if (!processAlive(pid)) fs.rmSync(path.join(dir, f), { force: true });
  }
}

function sliceChunk(c: PointChunk, a: number, b: number): PointChunk {
  const attributes: PointChunk['attributes'] = {};
  for (const [k, v] of Object.entries(c.attributes)) attributes[k] = v.subarray(a, b) as never;
  return { count: b - a, X: c.X.subarray(a, b), Y: c.Y.subarray(a, b), Z: c.Z.subarray(a, b), attributes };
}
