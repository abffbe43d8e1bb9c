/** writers.las: the points to a LAS/LAZ file, records encoded and LAZ chunks compressed on the kernel workers. */
import fs from 'node:fs';
import path from 'node:path';
import { z } from 'zod';
import { STANDARD_DIMENSIONS, createPointWriter, extraBytesDataType, type ExtraByteDescriptor, type PointWriter } from '@vantage/las';
import { processAlive } from '@vantage/store';
import { fileOption } from '../options.ts';
import { productPaths } from '../products.ts';
import { defineNode } from '../registry.ts';
import type { StreamInfo, Vec3 } from '../types.ts';

const STANDARD = new Set<string>(STANDARD_DIMENSIONS);

const LAZ_CHUNK_POINTS = 50_000;

export const lasWriter = defineNode({
  type: 'writers.las',
  // A plan written for files runs on stored datasets: settings of writers.attributes's options switch the node (applySettings).
  twin: 'writers.attributes',
  kind: 'writer',
  description: 'Writes the points to a LAS or LAZ file (by extension), keeping the input\'s point format, scale, offset, CRS and VLRs; attributes added by the plan become extra bytes. Side products of the stream (e.g. change regions) go beside it as <file without .las/.laz><extension> (e.g. out.geojson). The files appear atomically when the whole run succeeded.',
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
    /** Side products written beside the file, renamed into place on commit. */
    const besides: { tmp: string; target: string }[] = [];
    return {
      open(inputs) {
        info = inputs.in;
        const dir = path.dirname(file);
        if (!fs.existsSync(dir)) throw new Error(`the folder of ${file} does not exist`);
        removeDeadTemporaries(file);
        for (const p of productPaths(info.products ?? [], file.replace(/\.la[sz]$/i, ''))) removeDeadTemporaries(p);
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
          ...added.map((d): ExtraByteDescriptor => ({ name: d.name.slice(0, 32), dataType: extraBytesDataType(d.type), description: (d.description ?? '').slice(0, 32), scale: d.scale, offset: d.offset })),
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
        // Side products of the stream (e.g. change regions) beside the file, published with it.
        const products = info.products ?? [];
        const paths = productPaths(products, file.replace(/\.la[sz]$/i, ''));
        for (let k = 0; k < products.length; k++) {
          const tmp = `${paths[k]}.tmp-${process.pid}`;
          fs.writeFileSync(tmp, await products[k].content);
          besides.push({ tmp, target: paths[k] });
        }
        io.result({ path: file, points, ...(paths.length ? { products: Object.fromEntries(products.map((p, k) => [p.name, paths[k]])) } : {}) });
      },
      async commit() {
        await writer?.close();
        writer = null;
        for (const b of besides.splice(0)) fs.renameSync(b.tmp, b.target);
      },
      async abort() {
        await writer?.abort();
        writer = null;
        for (const b of besides.splice(0)) fs.rmSync(b.tmp, { force: true });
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
