import { open, type FileHandle } from 'node:fs/promises';
import type { PointChunk } from './types.ts';
import { LasError } from './errors.ts';
import { parseHeader, pointDataEnd, readExact, type LasHeader } from './header.ts';
import { decodeRecords } from './codec.ts';
import { LazChunkReader, checkLaszip, getLazPerf, readChunkTable, type LazChunk } from './laz.ts';

export interface ReadOptions {
  /** Largest batch in points (default 1 Mi for LAS; LAZ batches are at most one chunk). */
  maxPoints?: number;
  /** LAZ only: decode just the chunks [start, end) of `lazChunks`, so workers can split a file between them. */
  lazChunkRange?: [number, number];
  /** LAS only: just the records [first, end), for the same purpose. */
  pointRange?: [number, number];
  /**
   * `records` only: batches share one buffer, each valid until the next is asked for. For callers that
   * consume a batch at once: a worker reading a part otherwise leaves a batch of garbage per batch read.
   */
  reuse?: boolean;
}

export interface PointFileReader {
  header: LasHeader;
  /** Raw uncompressed records (recordLength bytes each, standard LAS layout). Each batch is a fresh buffer unless `reuse`. */
  records(opts?: ReadOptions): AsyncIterable<{ count: number; data: Uint8Array }>;
  /** Decoded struct-of-arrays batches. */
  chunks(opts?: ReadOptions): AsyncIterable<PointChunk>;
  /** For LAZ files: the chunk table (offset/bytes/points per chunk). */
  lazChunks?: LazChunk[];
  close(): Promise<void>;
}

export interface OpenOptions {
  /** LAZ: reject chunks whose decoded points lie far outside the header bounds (corruption check). Default true. */
  checkBounds?: boolean;
}

const DEFAULT_MAX = 1 << 20;

/** Open a LAS or LAZ (incl. COPC, read as plain LAZ) file; validates the header (and the chunk table for LAZ). */
export async function openPointFile(path: string, options: OpenOptions = {}): Promise<PointFileReader> {
  const fh = await open(path, 'r');
  try {
    const st = await fh.stat();
    const header = await parseHeader(fh, path, st.size);
    if (header.compressed) {
      checkLaszip(header);
      const chunks = await readChunkTable(fh, header);
      const m = await getLazPerf();
      return makeReader(fh, header, (max, o) => {
        if (o?.pointRange) throw new LasError(path, 'pointRange', 'point ranges exist only for uncompressed LAS files; use lazChunkRange');
        const range = o?.lazChunkRange;
        return new LazChunkReader(m, fh, header, options.checkBounds ?? true).records(range ? chunks.slice(range[0], range[1]) : chunks, max, o?.reuse ?? false);
      }, chunks);
    }
    const end = pointDataEnd(header);
    const avail = Math.floor(Math.max(0, end - header.offsetToPointData) / header.recordLength);
    if (avail < header.pointCount) {
      throw new LasError(path, 'pointCount', `header says ${header.pointCount} points but the file holds only ${avail} records of ${header.recordLength} bytes after offset ${header.offsetToPointData} (truncated points?)`);
    }
    return makeReader(fh, header, (max, o) => {
      if (o?.lazChunkRange) throw new LasError(path, 'lazChunkRange', 'chunk ranges exist only for LAZ files');
      const [first, end] = o?.pointRange ?? [0, header.pointCount];
      if (!(Number.isInteger(first) && Number.isInteger(end) && first >= 0 && first <= end && end <= header.pointCount)) {
        throw new LasError(path, 'pointRange', `[${first}, ${end}) is not a range of the file's ${header.pointCount} points`);
      }
      return lasRecords(fh, header, max, first, end, o?.reuse ?? false);
    });
  } catch (e) {
    await fh.close();
    throw e;
  }
}

async function* lasRecords(fh: FileHandle, h: LasHeader, maxPoints: number, first: number, end: number, reuse: boolean): AsyncGenerator<{ count: number; data: Uint8Array }> {
  const rl = h.recordLength;
  const batch = Math.max(1, Math.min(maxPoints, Math.floor((256 * 1024 * 1024) / rl)));
  let done = first;
  let shared: Uint8Array | undefined;
  while (done < end) {
    const n = Math.min(batch, end - done);
    if (reuse) shared ??= new Uint8Array(Math.min(batch, end - first) * rl);
    const data = await readExact(fh, h.offsetToPointData + done * rl, n * rl, h.path, 'points', 'truncated points: file ends inside the point records', shared);
    done += n;
    yield { count: n, data };
  }
}

type Source = (max: number, opts?: ReadOptions) => AsyncIterable<{ count: number; data: Uint8Array }>;

function makeReader(fh: FileHandle, header: LasHeader, src: Source, lazChunks?: LazChunk[]): PointFileReader {
  let closed = false;
  const check = () => { if (closed) throw new LasError(header.path, 'reader', 'reader is closed'); };
  return {
    header,
    lazChunks,
    records(opts) { check(); return src(opts?.maxPoints ?? DEFAULT_MAX, opts); },
    chunks(opts) {
      check();
      const it = src(opts?.maxPoints ?? DEFAULT_MAX, opts);
      return (async function* () {
        for await (const r of it) yield decodeRecords(header, r.data, r.count);
      })();
    },
    async close() { if (!closed) { closed = true; await fh.close(); } },
  };
}
