import { open, type FileHandle } from 'node:fs/promises';
import type { Bounds3, PointChunk } from './types.ts';
import { LasError, lasWarning } from './errors.ts';
import { boundsUsable, parseHeader, readExact, type LasHeader } from './header.ts';
import { decodeRecords } from './records.ts';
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
  /**
   * What is wrong with the file but did not stop reading it, each naming the file: the header's (counts,
   * VLRs, chunk table) from the start, and after a whole pass the points that lie outside the header bounds.
   */
  warnings: string[];
  /** Real-coordinate bounds of every point read so far (undefined before the first): the true bounds after a whole pass. */
  seenBounds(): Bounds3 | undefined;
  close(): Promise<void>;
}

export interface OpenOptions {
  /** Called with each warning as it arises (they are also in `warnings`). */
  onWarning?: (message: string) => void;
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
      return makeReader(fh, header, options, (max, o) => {
        if (o?.pointRange) throw new LasError(path, 'pointRange', 'point ranges exist only for uncompressed LAS files; use lazChunkRange');
        const range = o?.lazChunkRange;
        return new LazChunkReader(m, fh, header).records(range ? chunks.slice(range[0], range[1]) : chunks, max, o?.reuse ?? false);
      }, chunks);
    }
    return makeReader(fh, header, options, (max, o) => {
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

function makeReader(fh: FileHandle, header: LasHeader, options: OpenOptions, src: Source, lazChunks?: LazChunk[]): PointFileReader {
  let closed = false;
  const check = () => { if (closed) throw new LasError(header.path, 'reader', 'reader is closed'); };
  const warnings = [...header.warnings];
  for (const w of warnings) options.onWarning?.(w);
  // integer-grid bounds of what was read: x, y, z minima then maxima
  const grid = [Infinity, Infinity, Infinity, -Infinity, -Infinity, -Infinity];
  let boundsChecked = false;
  const seenBounds = (): Bounds3 | undefined => gridToReal(header, grid);
  /** Every batch passes here: its bounds are noted; after a whole pass, points outside the header bounds are reported. */
  async function* tracked(it: AsyncIterable<{ count: number; data: Uint8Array }>, opts: ReadOptions | undefined): AsyncGenerator<{ count: number; data: Uint8Array }> {
    const whole = !opts?.lazChunkRange && !opts?.pointRange;
    let n = 0;
    for await (const r of it) {
      recordBounds(r.data, r.count, header.recordLength, grid);
      n += r.count;
      yield r;
    }
    if (whole && n === header.pointCount && !boundsChecked) {
      boundsChecked = true;
      const seen = seenBounds();
      for (const w of seen ? boundsWarnings(header, seen) : []) { warnings.push(w); options.onWarning?.(w); }
    }
  }
  return {
    header,
    lazChunks,
    warnings,
    seenBounds,
    // src is called at once, so that bad options throw here rather than at the first batch
    records(opts) { check(); return tracked(src(opts?.maxPoints ?? DEFAULT_MAX, opts), opts); },
    chunks(opts) {
      check();
      const it = tracked(src(opts?.maxPoints ?? DEFAULT_MAX, opts), opts);
      return (async function* () {
        for await (const r of it) yield decodeRecords(header, r.data, r.count);
      })();
    },
    async close() { if (!closed) { closed = true; await fh.close(); } },
  };
}

/** Widens `grid` (x, y, z minima then maxima) by the X/Y/Z integers of `count` records. */
function recordBounds(data: Uint8Array, count: number, rl: number, grid: number[]): void {
  if (!count) return;
  const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
  let x0 = grid[0]!, y0 = grid[1]!, z0 = grid[2]!, x1 = grid[3]!, y1 = grid[4]!, z1 = grid[5]!;
  for (let i = 0, p = 0; i < count; i++, p += rl) {
    const x = dv.getInt32(p, true), y = dv.getInt32(p + 4, true), z = dv.getInt32(p + 8, true);
    if (x < x0) x0 = x; if (x > x1) x1 = x;
    if (y < y0) y0 = y; if (y > y1) y1 = y;
    if (z < z0) z0 = z; if (z > z1) z1 = z;
  }
  grid[0] = x0; grid[1] = y0; grid[2] = z0; grid[3] = x1; grid[4] = y1; grid[5] = z1;
}

/** Real bounds of X/Y/Z grid bounds (minima then maxima), undefined for none: what a file reader reports (the generated-scene source too). */
export function gridToReal(h: Pick<LasHeader, 'scale' | 'offset'>, grid: number[]): Bounds3 | undefined {
  if (!(grid[0]! <= grid[3]!)) return undefined;
  const real = (k: number, v: number): number => v * h.scale[k]! + h.offset[k]!;
  // a negative scale turns the grid's minimum into the real maximum
  const lo = [0, 1, 2].map((k) => Math.min(real(k, grid[k]!), real(k, grid[k + 3]!)));
  const hi = [0, 1, 2].map((k) => Math.max(real(k, grid[k]!), real(k, grid[k + 3]!)));
  return { min: lo as [number, number, number], max: hi as [number, number, number] };
}

/**
 * Warnings for points outside the header bounds: real files often carry stale or rounded bounds, which
 * are read all the same. Within half a grid step (+ rounding of the reals) is no discrepancy.
 */
export function boundsWarnings(h: Pick<LasHeader, 'path' | 'min' | 'max' | 'scale'>, seen: Bounds3): string[] {
  if (!boundsUsable(h)) return []; // the header said so already
  const out: string[] = [];
  const f = (v: number): string => String(Number(v.toPrecision(10)));
  for (let k = 0; k < 3; k++) {
    const axis = 'xyz'[k]!;
    const tol = Math.abs(h.scale[k]!) * 0.51 + 1e-9 * Math.max(Math.abs(h.min[k]!), Math.abs(h.max[k]!));
    const below = h.min[k]! - seen.min[k]!, above = seen.max[k]! - h.max[k]!;
    if (below > tol) out.push(lasWarning(h.path, 'bounds', `${axis} min in header ${f(h.min[k]!)} is ${f(below)} above the lowest point (${f(seen.min[k]!)}): stale header bounds, the points are read all the same`));
    if (above > tol) out.push(lasWarning(h.path, 'bounds', `${axis} max in header ${f(h.max[k]!)} is ${f(above)} below the highest point (${f(seen.max[k]!)}): stale header bounds, the points are read all the same`));
  }
  return out;
}
