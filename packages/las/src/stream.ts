/**
 * LAS/LAZ written front to back into a sink (an HTTP response, a pipe): nothing is patched afterwards, so the
 * header's counts and bounds must be known before the first record. The caller counts first (a pass over
 * the same points, `RecordStats.addColumns`) and hands the counts in; the records written are counted again
 * and `finish` fails when the two disagree, so a header never lies about the records that follow it.
 *
 * LAZ: chunks of the encoder's chunk size are compressed and sent as they fill. The chunk table's size is
 * known only at the end, so the 8-byte table offset at the start of the point data is -1 and the real offset
 * follows the table as the file's last 8 bytes: LASzip's layout for writers that cannot seek back (LASzip,
 * laz-perf, lazrs and this package's reader look there). A streamed LAZ therefore carries no EVLRs.
 */
import type { Vlr } from './types.ts';
import { LasError } from './errors.ts';
import type { RecordLayout } from './records.ts';
import { RecordStats, buildHeader, prepareFile, vlrBytes, type WriterOptions } from './writer.ts';

export interface PointStream {
  /** Layout of the records this stream expects (use with encodeRecords). */
  readonly layout: RecordLayout;
  /** Bytes of the whole output when known up front (LAS: header + VLRs + records + EVLRs); undefined for LAZ. */
  readonly totalBytes: number | undefined;
  /** Raw records in `layout` (the stream keeps a reference until the sink took them: pass fresh buffers). */
  writeRecords(data: Uint8Array, count: number): Promise<void>;
  /** After the last records: the rest (LAZ: last chunk, chunk table, table offset; LAS: EVLRs). */
  finish(): Promise<void>;
}

/**
 * Prepares a stream: the header (from `expected`), the VLRs and, for LAZ, the -1 table offset go to `sink`
 * with the first records (or on `finish`), so the caller can still announce `totalBytes`. `sink` resolves once it can take more (backpressure); a rejection stops the stream. `label` names the output in errors.
 */
export async function createPointStream(label: string, opts: WriterOptions, expected: RecordStats, sink: (bytes: Uint8Array) => Promise<void>): Promise<PointStream> {
  const { layout, file: f, encoder, chunkSize } = await prepareFile(label, opts);
  if (encoder && f.evlrs.length) {
    throw new LasError(label, 'evlrs', `a streamed LAZ cannot carry EVLRs (${f.evlrs.map((v) => `${v.userId}/${v.recordId}`).join(', ')}): write a file instead`);
  }
  const rl = layout.recordLength;
  const evlrBytes = f.evlrs.reduce((s, v) => s + 60 + v.data.length, 0);
  const evlrStart = f.offsetToPointData + expected.count * rl;
  let pos = 0;
  const put = async (b: Uint8Array): Promise<void> => {
    pos += b.length;
    await sink(b);
  };
  // One buffer for header and VLRs (a sink sees few, larger writes).
  const head = new Uint8Array(f.offsetToPointData + (encoder ? 8 : 0));
  head.set(buildHeader(opts, f, layout, expected, evlrStart), 0);
  let p = f.headerSize;
  for (const v of f.vlrs) for (const b of vlrBytes(v, false)) { head.set(b, p); p += b.length; }
  if (encoder) new DataView(head.buffer).setBigInt64(p, -1n, true);
  let started = false;
  const start = async (): Promise<void> => {
    if (started) return;
    started = true;
    await put(head);
  };

  const written = new RecordStats(layout.pointFormat, rl);
  const sizes: { bytes: number; points: number }[] = [];
  const pending = encoder ? new Uint8Array(chunkSize * rl) : null;
  let pendingCount = 0;
  let finished = false;

  // With `compressChunk` (worker threads), up to `lazInflight` chunks are compressed while the caller
  // prepares the next records; they are sent in order.
  const inflight: { chunk: Promise<Uint8Array>; points: number }[] = [];
  const maxInflight = Math.max(1, opts.lazInflight ?? 2);
  const sendOldest = async (): Promise<void> => {
    const { chunk, points } = inflight.shift()!;
    const c = await chunk;
    sizes.push({ bytes: c.length, points });
    await put(c);
  };
  const compressPending = async (): Promise<void> => {
    if (!pendingCount) return;
    const n = pendingCount;
    pendingCount = 0;
    if (!opts.compressChunk) {
      const c = encoder!.compressChunk(pending!.subarray(0, n * rl), n);
      sizes.push({ bytes: c.length, points: n });
      return put(c);
    }
    const chunk = opts.compressChunk(pending!.slice(0, n * rl), n);
    chunk.catch(() => undefined); // awaited in order by sendOldest; not unhandled meanwhile
    inflight.push({ chunk, points: n });
    if (inflight.length >= maxInflight) await sendOldest();
  };

  return {
    layout,
    totalBytes: encoder ? undefined : evlrStart + evlrBytes,
    async writeRecords(data, n) {
      if (finished) throw new LasError(label, 'writer', 'stream is finished');
      if (data.length < n * rl) throw new LasError(label, 'writeRecords', `${data.length} bytes < ${n} records of ${rl}`);
      if (written.count + n > expected.count) throw new LasError(label, 'pointCount', `more points written than the ${expected.count} the header announced`);
      await start();
      written.add(data, n);
      const bytes = data.subarray(0, n * rl);
      if (!pending) return put(bytes);
      let off = 0;
      while (off < bytes.length) {
        const take = Math.min(bytes.length - off, (chunkSize - pendingCount) * rl);
        pending.set(bytes.subarray(off, off + take), pendingCount * rl);
        pendingCount += take / rl;
        off += take;
        if (pendingCount === chunkSize) await compressPending();
      }
    },
    async finish() {
      if (finished) return;
      finished = true;
      await start();
      if (!written.sameAs(expected)) {
        throw new LasError(label, 'header', `the points written (${written.count}) do not match the counts and bounds announced in the header (${expected.count}); the output is incomplete`);
      }
      if (encoder) {
        await compressPending();
        while (inflight.length) await sendOldest();
        const tableAt = pos;
        await put(encoder.chunkTable(sizes));
        const tail = new Uint8Array(8);
        new DataView(tail.buffer).setBigInt64(0, BigInt(tableAt), true);
        await put(tail);
        return;
      }
      for (const v of f.evlrs as Vlr[]) for (const b of vlrBytes(v, true)) await put(b);
    },
  };
}
