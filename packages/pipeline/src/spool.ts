/**
 * Holds the packages a blocking node (one that needs all its input before it can emit, like statistical
 * outlier removal) must replay later: in memory up to a byte budget, then appended to a scratch file.
 */
import fs from 'node:fs';
import path from 'node:path';
import { allocArray, type ScalarType, type TypedArray } from '@vantage/las';
import type { PointPackage } from './types.ts';

const TYPE_OF = new Map<unknown, ScalarType>([
  [Uint8Array, 'u8'], [Int8Array, 'i8'], [Uint16Array, 'u16'], [Int16Array, 'i16'], [Uint32Array, 'u32'], [Int32Array, 'i32'],
  [BigUint64Array, 'u64'], [BigInt64Array, 'i64'], [Float32Array, 'f32'], [Float64Array, 'f64'],
]);

export function packageBytes(p: PointPackage): number {
  let b = p.X.byteLength + p.Y.byteLength + p.Z.byteLength;
  for (const a of Object.values(p.attributes)) b += a.byteLength;
  return b;
}

type Entry = { mem: PointPackage } | { pos: number; len: number };

export class PackageSpool {
  private entries: Entry[] = [];
  private memBytes = 0;
  private fd: number | null = null;
  private filePos = 0;
  private readonly file: string;
  /** Bytes written to disk, for tests and progress. */
  spilledBytes = 0;

  constructor(dir: string, private readonly budget: number) {
    fs.mkdirSync(dir, { recursive: true });
    this.file = path.join(dir, 'spool.bin');
  }

  get length(): number {
    return this.entries.length;
  }

  put(p: PointPackage): void {
    const bytes = packageBytes(p);
    if (this.memBytes + bytes <= this.budget) {
      this.entries.push({ mem: p });
      this.memBytes += bytes;
      return;
    }
    const cols: [string, TypedArray][] = [['X', p.X], ['Y', p.Y], ['Z', p.Z], ...Object.entries(p.attributes)];
    const head = Buffer.from(JSON.stringify({ seq: p.seq, start: p.start, count: p.count, cols: cols.map(([n, a]) => [n, TYPE_OF.get(a.constructor)]) }));
    const len = Buffer.alloc(4);
    len.writeUInt32LE(head.length);
    this.fd ??= fs.openSync(this.file, 'w+');
    const start = this.filePos;
    const write = (b: Uint8Array) => {
      let off = 0;
      while (off < b.length) off += fs.writeSync(this.fd!, b, off, b.length - off, this.filePos + off);
      this.filePos += b.length;
    };
    write(len);
    write(head);
    for (const [, a] of cols) write(new Uint8Array(a.buffer, a.byteOffset, a.byteLength));
    this.entries.push({ pos: start, len: this.filePos - start });
    this.spilledBytes += this.filePos - start;
  }

  /** The packages in the order they were put; each is handed out once. */
  *replay(): Generator<PointPackage> {
    for (let i = 0; i < this.entries.length; i++) {
      const e = this.entries[i];
      this.entries[i] = { pos: 0, len: 0 };
      if ('mem' in e) {
        this.memBytes -= packageBytes(e.mem);
        yield e.mem;
        continue;
      }
      const buf = Buffer.allocUnsafe(e.len);
      let off = 0;
      while (off < e.len) off += fs.readSync(this.fd!, buf, off, e.len - off, e.pos + off);
      const hl = buf.readUInt32LE(0);
      const head = JSON.parse(buf.subarray(4, 4 + hl).toString()) as { seq: number; start: number; count: number; cols: [string, ScalarType][] };
      let pos = 4 + hl;
      const arrays: Record<string, TypedArray> = {};
      for (const [name, type] of head.cols) {
        const a = allocArray(type, head.count);
        new Uint8Array(a.buffer).set(buf.subarray(pos, pos + a.byteLength));
        pos += a.byteLength;
        arrays[name] = a;
      }
      const { X, Y, Z, ...attributes } = arrays;
      yield { seq: head.seq, start: head.start, count: head.count, X: X as Int32Array, Y: Y as Int32Array, Z: Z as Int32Array, attributes };
    }
  }

  close(): void {
    if (this.fd !== null) fs.closeSync(this.fd);
    this.fd = null;
    fs.rmSync(this.file, { force: true });
    this.entries = [];
  }
}
