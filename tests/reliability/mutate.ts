/**
 * Mutations of LAS/LAZ files for the fuzz campaign. Every mutation resolves to primitive byte edits on the
 * seed (set bytes, insert, delete, truncate, append), so a failing case is stored and replayed as
 * "seed + edits" and can be minimised by dropping edits or truncating. Positions come from the seed's
 * structure (header fields, VLRs, EVLRs, LASzip VLR, extra-bytes descriptors, chunk table, chunks) as the
 * project's reader found it in the unmutated seed.
 */
import { openPointFile } from '@vantage/las';

export type Edit =
  | { op: 'set'; at: number; hex: string }
  | { op: 'insert'; at: number; hex: string }
  | { op: 'delete'; at: number; len: number }
  | { op: 'truncate'; len: number }
  | { op: 'append'; hex: string };

export interface Mutation { what: string; edits: Edit[] }

/** Where things are in a seed (file offsets). */
export interface Layout {
  size: number;
  versionMinor: number;
  headerSize: number;
  offsetToPointData: number;
  recordLength: number;
  pointCount: number;
  compressed: boolean;
  vlrs: { start: number; userId: string; recordId: number; dataLength: number }[];
  evlrs: { start: number; dataLength: number }[];
  /** LAZ: the 8-byte chunk table pointer is at offsetToPointData; the table itself at `chunkTable`. */
  chunkTable?: number;
  chunks: { offset: number; bytes: number }[];
}

export async function layoutOf(file: string, size: number): Promise<Layout> {
  const r = await openPointFile(file);
  try {
    const h = r.header;
    const chunks = (r.lazChunks ?? []).map((c) => ({ offset: c.offset, bytes: c.bytes }));
    const last = chunks[chunks.length - 1];
    return {
      size, versionMinor: h.versionMinor, headerSize: h.headerSize, offsetToPointData: h.offsetToPointData, recordLength: h.recordLength,
      pointCount: h.pointCount, compressed: h.compressed,
      vlrs: h.vlrs.map((v) => ({ start: v.dataOffset! - 54, userId: v.userId, recordId: v.recordId, dataLength: v.dataLength ?? v.data.length })),
      evlrs: h.evlrs.map((v) => ({ start: v.dataOffset! - 60, dataLength: v.dataLength ?? v.data.length })),
      chunkTable: h.compressed && h.pointCount > 0 ? (last ? last.offset + last.bytes : undefined) : undefined,
      chunks,
    };
  } finally {
    await r.close();
  }
}

type Kind = 'u8' | 'u16' | 'u32' | 'u64' | 'i64' | 'f64';
const SIZE: Record<Kind, number> = { u8: 1, u16: 2, u32: 4, u64: 8, i64: 8, f64: 8 };

const hex = (b: Uint8Array): string => Buffer.from(b).toString('hex');

function encode(kind: Kind, v: number | bigint): Uint8Array {
  const b = new Uint8Array(SIZE[kind]);
  const dv = new DataView(b.buffer);
  switch (kind) {
    case 'u8': dv.setUint8(0, Number(v) & 0xff); break;
    case 'u16': dv.setUint16(0, Number(v) & 0xffff, true); break;
    case 'u32': dv.setUint32(0, Number(BigInt.asUintN(32, BigInt(Math.trunc(Number(v))))), true); break;
    case 'u64': dv.setBigUint64(0, BigInt.asUintN(64, typeof v === 'bigint' ? v : BigInt(Math.trunc(v))), true); break;
    case 'i64': dv.setBigInt64(0, BigInt.asIntN(64, typeof v === 'bigint' ? v : BigInt(Math.trunc(v))), true); break;
    case 'f64': dv.setFloat64(0, Number(v), true); break;
  }
  return b;
}

function read(bytes: Uint8Array, kind: Kind, at: number): number {
  if (at + SIZE[kind] > bytes.length) return 0;
  const dv = new DataView(bytes.buffer, bytes.byteOffset, bytes.byteLength);
  switch (kind) {
    case 'u8': return dv.getUint8(at);
    case 'u16': return dv.getUint16(at, true);
    case 'u32': return dv.getUint32(at, true);
    case 'u64': return Number(dv.getBigUint64(at, true));
    case 'i64': return Number(dv.getBigInt64(at, true));
    case 'f64': return dv.getFloat64(at, true);
  }
}

/** Boundary values of a numeric field: 0, -1 (all ones), max, NaN, huge, off-by-one of the current value, random. */
function boundary(kind: Kind, cur: number, r: () => number): number | bigint {
  if (kind === 'f64') {
    const vals = [0, -0, -1, 1, NaN, Infinity, -Infinity, 1e308, -1e308, 5e-324, 1e-12, 1e20, -1e20, cur * 1e6, -cur, cur + 1, cur * 1.0000001, (r() - 0.5) * 2e9];
    return vals[Math.floor(r() * vals.length)]!;
  }
  const bits = SIZE[kind] * 8;
  const max = 2n ** BigInt(bits) - 1n;
  const c = BigInt(Math.trunc(cur));
  const vals: bigint[] = [0n, 1n, max, max - 1n, -1n, c + 1n, c - 1n, c * 2n, c + 1065n, BigInt(Math.floor(r() * 2 ** Math.min(bits, 52)))];
  if (bits > 8) vals.push(2n ** BigInt(bits - 1), 2n ** BigInt(bits - 1) - 1n);
  if (bits === 64) vals.push(2n ** 53n, 2n ** 53n + 1n, 2n ** 62n);
  return vals[Math.floor(r() * vals.length)]!;
}

interface Field { name: string; at: number; kind: Kind }

function headerFields(l: Layout): Field[] {
  const f: Field[] = [
    { name: 'fileSourceId', at: 4, kind: 'u16' }, { name: 'globalEncoding', at: 6, kind: 'u16' },
    { name: 'versionMajor', at: 24, kind: 'u8' }, { name: 'versionMinor', at: 25, kind: 'u8' },
    { name: 'creationDay', at: 90, kind: 'u16' }, { name: 'creationYear', at: 92, kind: 'u16' },
    { name: 'headerSize', at: 94, kind: 'u16' }, { name: 'offsetToPointData', at: 96, kind: 'u32' },
    { name: 'numberOfVlrs', at: 100, kind: 'u32' }, { name: 'pointFormat', at: 104, kind: 'u8' },
    { name: 'recordLength', at: 105, kind: 'u16' }, { name: 'legacyPointCount', at: 107, kind: 'u32' },
  ];
  for (let k = 0; k < 5; k++) f.push({ name: `legacyPointsByReturn[${k}]`, at: 111 + 4 * k, kind: 'u32' });
  ['X', 'Y', 'Z'].forEach((a, k) => {
    f.push({ name: `scale${a}`, at: 131 + 8 * k, kind: 'f64' }, { name: `offset${a}`, at: 155 + 8 * k, kind: 'f64' });
    f.push({ name: `max${a}`, at: 179 + 16 * k, kind: 'f64' }, { name: `min${a}`, at: 187 + 16 * k, kind: 'f64' });
  });
  if (l.versionMinor >= 3) f.push({ name: 'waveformStart', at: 227, kind: 'u64' });
  if (l.versionMinor >= 4) {
    f.push({ name: 'evlrStart', at: 235, kind: 'u64' }, { name: 'numberOfEvlrs', at: 243, kind: 'u32' }, { name: 'pointCount', at: 247, kind: 'u64' });
    for (let k = 0; k < 15; k++) f.push({ name: `pointsByReturn[${k}]`, at: 255 + 8 * k, kind: 'u64' });
  }
  return f;
}

const pick = <T>(r: () => number, a: readonly T[]): T => a[Math.floor(r() * a.length)]!;
const int = (r: () => number, lo: number, hi: number): number => lo + Math.floor(r() * (hi - lo + 1));
const randomBytes = (r: () => number, n: number): Uint8Array => Uint8Array.from({ length: n }, () => Math.floor(r() * 256));

function setField(bytes: Uint8Array, f: Field, r: () => number, what: string): Mutation {
  const v = boundary(f.kind, read(bytes, f.kind, f.at), r);
  return { what: `${what}=${typeof v === 'bigint' ? v.toString() : String(v)}`, edits: [{ op: 'set', at: f.at, hex: hex(encode(f.kind, v)) }] };
}

/** Offsets where a truncation, insertion or deletion is most telling. */
function boundaries(l: Layout): number[] {
  const b = [0, 4, 24, 100, 104, 107, 131, 179, 227, 235, 247, 375, l.headerSize - 1, l.headerSize, l.offsetToPointData - 1, l.offsetToPointData, l.offsetToPointData + 8, l.size - 1];
  for (const v of l.vlrs) b.push(v.start, v.start + 20, v.start + 54, v.start + 54 + v.dataLength - 1);
  for (const v of l.evlrs) b.push(v.start, v.start + 60, v.start + 60 + v.dataLength);
  for (const c of l.chunks) b.push(c.offset, c.offset + 1, c.offset + l.recordLength, c.offset + c.bytes - 1);
  if (l.chunkTable !== undefined) b.push(l.chunkTable, l.chunkTable + 4, l.chunkTable + 8, l.chunkTable + 9);
  if (!l.compressed && l.pointCount > 0) {
    const end = l.offsetToPointData + l.pointCount * l.recordLength;
    b.push(end - l.recordLength, end - 1, end - Math.floor(l.recordLength / 2), l.offsetToPointData + l.recordLength);
  }
  return b.filter((x) => x >= 0 && x <= l.size);
}

type Op = (bytes: Uint8Array, l: Layout, r: () => number) => Mutation | undefined;

const OPS: { name: string; weight: number; op: Op }[] = [
  { name: 'header', weight: 30, op: (b, l, r) => { const f = pick(r, headerFields(l)); return setField(b, f, r, `header.${f.name}`); } },
  {
    name: 'pointFormatByte', weight: 3, op: (b, _l, r) => {
      const pf = b[104]! & 0x3f;
      const v = pick(r, [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 63, pf | 0x80, pf | 0x40, pf | 0xc0, pf ^ 0x80, 255]);
      return { what: `header.pointFormat byte=${v}`, edits: [{ op: 'set', at: 104, hex: hex(Uint8Array.of(v)) }] };
    },
  },
  {
    name: 'vlr', weight: 12, op: (b, l, r) => {
      if (!l.vlrs.length) return undefined;
      const k = int(r, 0, l.vlrs.length - 1), v = l.vlrs[k]!;
      const choice = int(r, 0, 3);
      if (choice === 0) return setField(b, { name: 'recordLengthAfterHeader', at: v.start + 20, kind: 'u16' }, r, `vlr[${k}].length`);
      if (choice === 1) return setField(b, { name: 'recordId', at: v.start + 18, kind: 'u16' }, r, `vlr[${k}].recordId`);
      if (choice === 2) {
        const id = pick(r, ['laszip encoded', 'LASF_Projection', 'LASF_Spec', 'copc', '', 'x'.repeat(16)]);
        const rec = pick(r, [22204, 2111, 2112, 34735, 34736, 34737, 4, 1, 0, 65535]);
        const bytes = new Uint8Array(18);
        bytes.set(new TextEncoder().encode(id).subarray(0, 16));
        new DataView(bytes.buffer).setUint16(16, rec, true);
        return { what: `vlr[${k}] becomes ${id}/${rec}`, edits: [{ op: 'set', at: v.start + 2, hex: hex(bytes) }] };
      }
      if (!v.dataLength) return undefined;
      const at = v.start + 54 + int(r, 0, v.dataLength - 1);
      return { what: `vlr[${k}] (${v.userId}/${v.recordId}) data byte @${at}`, edits: [{ op: 'set', at, hex: hex(randomBytes(r, Math.min(4, v.start + 54 + v.dataLength - at))) }] };
    },
  },
  { name: 'vlrCount', weight: 3, op: (b, l, r) => ({ what: 'numberOfVlrs lies', edits: [{ op: 'set', at: 100, hex: hex(encode('u32', l.vlrs.length + int(r, 1, 3))) }] }) },
  {
    name: 'laszip', weight: 10, op: (b, l, r) => {
      const v = l.vlrs.find((x) => x.userId === 'laszip encoded' && x.recordId === 22204);
      if (!v) return undefined;
      const d = v.start + 54;
      const n = read(b, 'u16', d + 32);
      const fields: Field[] = [
        { name: 'compressor', at: d, kind: 'u16' }, { name: 'coder', at: d + 2, kind: 'u16' }, { name: 'versionMajor', at: d + 4, kind: 'u8' },
        { name: 'options', at: d + 8, kind: 'u32' }, { name: 'chunkSize', at: d + 12, kind: 'u32' }, { name: 'specialEvlrs', at: d + 16, kind: 'i64' },
        { name: 'numItems', at: d + 32, kind: 'u16' },
      ];
      for (let k = 0; k < n; k++) fields.push({ name: `item[${k}].type`, at: d + 34 + 6 * k, kind: 'u16' }, { name: `item[${k}].size`, at: d + 36 + 6 * k, kind: 'u16' }, { name: `item[${k}].version`, at: d + 38 + 6 * k, kind: 'u16' });
      const f = pick(r, fields);
      if (f.name === 'compressor' && r() < 0.5) return { what: 'laszip.compressor small', edits: [{ op: 'set', at: f.at, hex: hex(encode('u16', int(r, 0, 4))) }] };
      return setField(b, f, r, `laszip.${f.name}`);
    },
  },
  {
    name: 'extraBytes', weight: 4, op: (b, l, r) => {
      const v = l.vlrs.find((x) => x.userId === 'LASF_Spec' && x.recordId === 4);
      if (!v || v.dataLength < 192) return undefined;
      const d = v.start + 54 + 192 * int(r, 0, Math.floor(v.dataLength / 192) - 1);
      const c = int(r, 0, 2);
      if (c === 0) return { what: 'extraBytes.dataType', edits: [{ op: 'set', at: d + 2, hex: hex(Uint8Array.of(pick(r, [0, 1, 10, 11, 30, 31, 200, 255]))) }] };
      if (c === 1) return { what: 'extraBytes.options', edits: [{ op: 'set', at: d + 3, hex: hex(Uint8Array.of(int(r, 0, 255))) }] };
      return setField(b, { name: 'scale', at: d + 112, kind: 'f64' }, r, 'extraBytes.scale');
    },
  },
  {
    name: 'evlr', weight: 3, op: (b, l, r) => {
      if (!l.evlrs.length) return undefined;
      const v = pick(r, l.evlrs);
      return setField(b, { name: 'length', at: v.start + 20, kind: 'u64' }, r, 'evlr.length');
    },
  },
  {
    name: 'chunkTable', weight: 10, op: (b, l, r) => {
      if (!l.compressed || l.pointCount === 0) return undefined;
      const c = int(r, 0, 3);
      if (c === 0 || l.chunkTable === undefined) {
        const vals = [0, -1, l.size, l.size - 8, l.size + 8, l.offsetToPointData, l.offsetToPointData + 8, (l.chunkTable ?? 0) + 1, (l.chunkTable ?? 0) - 1, 2 ** 62];
        const v = pick(r, vals);
        return { what: `chunkTable.offset=${v}`, edits: [{ op: 'set', at: l.offsetToPointData, hex: hex(encode('i64', BigInt(v))) }] };
      }
      if (c === 1) return setField(b, { name: 'version', at: l.chunkTable, kind: 'u32' }, r, 'chunkTable.version');
      if (c === 2) return setField(b, { name: 'count', at: l.chunkTable + 4, kind: 'u32' }, r, 'chunkTable.count');
      const at = int(r, l.chunkTable + 8, l.size - 1);
      return { what: `chunkTable byte @${at}`, edits: [{ op: 'set', at, hex: hex(randomBytes(r, 1)) }] };
    },
  },
  {
    name: 'truncate', weight: 14, op: (_b, l, r) => {
      const len = r() < 0.6 ? pick(r, boundaries(l)) + int(r, -1, 1) : int(r, 0, l.size - 1);
      const n = Math.max(0, Math.min(l.size - 1, len));
      return { what: `truncate to ${n} of ${l.size}`, edits: [{ op: 'truncate', len: n }] };
    },
  },
  {
    name: 'bitflip', weight: 14, op: (_b, l, r) => {
      const region = pick(r, ['header', 'vlrs', 'points', 'any', 'any']);
      const [lo, hi] = region === 'header' ? [0, l.headerSize] : region === 'vlrs' ? [l.headerSize, l.offsetToPointData] : region === 'points' ? [l.offsetToPointData, Math.min(l.size, l.offsetToPointData + 256)] : [0, l.size];
      if (hi <= lo) return undefined;
      const edits: Edit[] = [];
      const flips = int(r, 1, 8);
      const scratch = new Map<number, number>();
      for (let i = 0; i < flips; i++) {
        const at = int(r, lo, hi - 1);
        scratch.set(at, (scratch.get(at) ?? 0) ^ (1 << int(r, 0, 7)));
      }
      for (const [at, mask] of scratch) edits.push({ op: 'set', at, hex: `xor${mask.toString(16).padStart(2, '0')}` });
      return { what: `${flips} bit flips in ${region}`, edits };
    },
  },
  {
    name: 'insert', weight: 5, op: (_b, l, r) => {
      const at = r() < 0.6 ? pick(r, boundaries(l)) : int(r, 0, l.size);
      const n = int(r, 1, 16);
      return { what: `insert ${n} bytes @${at}`, edits: [{ op: 'insert', at, hex: hex(r() < 0.3 ? new Uint8Array(n) : randomBytes(r, n)) }] };
    },
  },
  {
    name: 'delete', weight: 5, op: (_b, l, r) => {
      const at = r() < 0.6 ? pick(r, boundaries(l)) : int(r, 0, l.size - 1);
      return { what: `delete bytes @${at}`, edits: [{ op: 'delete', at, len: int(r, 1, 16) }] };
    },
  },
  {
    name: 'append', weight: 3, op: (b, l, r) => {
      // Records beyond the count (a count smaller than the file), or trailing garbage.
      const tail = !l.compressed && l.pointCount > 0 ? b.subarray(l.offsetToPointData, l.offsetToPointData + l.recordLength * int(r, 1, 3)) : randomBytes(r, int(r, 1, 64));
      return { what: `append ${tail.length} bytes`, edits: [{ op: 'append', hex: hex(tail) }] };
    },
  },
];
const TOTAL = OPS.reduce((s, o) => s + o.weight, 0);

/** One to three mutations of the seed, chosen by `r`. */
export function mutate(bytes: Uint8Array, l: Layout, r: () => number): Mutation {
  const n = r() < 0.6 ? 1 : r() < 0.6 ? 2 : 3;
  const what: string[] = [];
  const edits: Edit[] = [];
  for (let tries = 0; what.length < n && tries < 20; tries++) {
    let x = r() * TOTAL;
    const o = OPS.find((op) => (x -= op.weight) < 0) ?? OPS[0]!;
    const m = o.op(bytes, l, r);
    if (!m) continue;
    what.push(m.what);
    edits.push(...m.edits);
  }
  return { what: what.join('; '), edits };
}

/**
 * Applies edits in a fixed order so positions stay those of the seed: byte sets first, then insertions and
 * deletions from the end backwards, then appends, then the shortest truncation.
 */
export function applyEdits(seed: Uint8Array, edits: Edit[]): Uint8Array {
  let b = Uint8Array.from(seed);
  for (const e of edits) {
    if (e.op !== 'set') continue;
    if (e.hex.startsWith('xor')) { if (e.at < b.length) b[e.at] ^= parseInt(e.hex.slice(3), 16); continue; }
    const v = Buffer.from(e.hex, 'hex');
    for (let i = 0; i < v.length && e.at + i < b.length; i++) b[e.at + i] = v[i]!;
  }
  const moves = edits.filter((e) => e.op === 'insert' || e.op === 'delete') as ({ op: 'insert'; at: number; hex: string } | { op: 'delete'; at: number; len: number })[];
  for (const e of moves.sort((x, y) => y.at - x.at)) {
    const at = Math.min(e.at, b.length);
    if (e.op === 'insert') {
      const v = Buffer.from(e.hex, 'hex');
      const nb = new Uint8Array(b.length + v.length);
      nb.set(b.subarray(0, at)); nb.set(v, at); nb.set(b.subarray(at), at + v.length);
      b = nb;
    } else {
      const end = Math.min(b.length, at + e.len);
      const nb = new Uint8Array(b.length - (end - at));
      nb.set(b.subarray(0, at)); nb.set(b.subarray(end), at);
      b = nb;
    }
  }
  for (const e of edits) {
    if (e.op !== 'append') continue;
    const v = Buffer.from(e.hex, 'hex');
    const nb = new Uint8Array(b.length + v.length);
    nb.set(b); nb.set(v, b.length);
    b = nb;
  }
  const cut = Math.min(...edits.filter((e) => e.op === 'truncate').map((e) => (e as { len: number }).len), b.length);
  return b.subarray(0, cut);
}
