import zlib from 'node:zlib';
import { Store } from '@vantage/store';
import { decodeNode, encodeNode } from '@vantage/codec';
const store = Store.open(process.argv[2], { create: false });
const C = zlib.constants;
function planeCuts(u: Uint8Array): number[] {
  const dv = new DataView(u.buffer, u.byteOffset); const n = dv.getUint32(4, true); const m = dv.getUint32(8, true); let p = 12; const cols: [number, number][] = [];
  for (let i = 0; i < m; i++) { const l = u[p++]; p += l + 3; const planes = u[p++]; const len = dv.getUint32(p, true); p += 4; cols.push([len, planes]); }
  const cuts: number[] = []; let q = p;
  for (const [len, planes] of cols) { let c = 0; for (let mm = planes; mm; mm &= mm - 1) c++; q += c; for (let b = 0; b < (len - c) / n; b++) { cuts.push(q); q += n; } }
  return cuts;
}
function compressSync(bytes: Uint8Array, cuts: number[], q: number, minBlock: number): Buffer {
  const z: any = zlib.createBrotliCompress({ params: { [C.BROTLI_PARAM_QUALITY]: q, [C.BROTLI_PARAM_LGWIN]: 10, [C.BROTLI_PARAM_SIZE_HINT]: bytes.length } });
  const h = z._handle, state = z._writeState as Uint32Array;
  const parts: Buffer[] = []; const out = Buffer.allocUnsafe(1 << 16);
  const segs: [number, number, number][] = []; let prev = 0;
  for (const c of cuts) if (c - prev >= minBlock) { segs.push([prev, c, C.BROTLI_OPERATION_FLUSH]); prev = c; }
  segs.push([prev, bytes.length, C.BROTLI_OPERATION_FINISH]);
  for (const [a, b, flag] of segs) {
    let inOff = a, inLen = b - a;
    for (;;) {
      h.writeSync(flag, bytes, inOff, inLen, out, 0, out.length);
      const availOut = state[0], availIn = state[1];
      const produced = out.length - availOut;
      if (produced) parts.push(Buffer.from(out.subarray(0, produced)));
      inOff += inLen - availIn; inLen = availIn;
      if (availOut !== 0 && inLen === 0) break;
    }
  }
  z.close();
  return Buffer.concat(parts);
}
for (const ds of store.listDatasets()) {
  const set: Uint8Array[] = []; let n = 0;
  for (const nd of store.nodes(ds.id)) { const raw = zlib.brotliDecompressSync(store.readNodePayload(ds.id, nd)); const c: any = decodeNode(new Uint8Array(raw.buffer, raw.byteOffset, raw.byteLength)); n += c.count; set.push(encodeNode(c)); }
  for (let r = 0; r < 2; r++) {
    let t = performance.now(); let size = 0;
    for (const b of set) size += zlib.brotliCompressSync(b, { params: { [C.BROTLI_PARAM_QUALITY]: 2, [C.BROTLI_PARAM_LGWIN]: 10, [C.BROTLI_PARAM_SIZE_HINT]: b.length } }).length;
    console.log(ds.id, 'q2 win10 whole', (size / n).toFixed(3), (performance.now() - t).toFixed(0), 'ms');
    for (const mb of [4096, 16384]) {
      t = performance.now(); size = 0;
      for (const b of set) { const c = compressSync(b, planeCuts(b), 2, mb); size += c.length; if (r === 0) { const d = zlib.brotliDecompressSync(c); if (Buffer.compare(d, Buffer.from(b)) !== 0) throw new Error('mismatch'); } }
      console.log(ds.id, 'q2 win10 flush planes min', mb, (size / n).toFixed(3), (performance.now() - t).toFixed(0), 'ms');
    }
  }
}
