import { describe, expect, it } from 'vitest';
import { LazEncoder, VARIABLE_CHUNK_SIZE } from '../src/index.js';
import { DATA, buildLaz, decodeBytes, decodeFile, firstDiff, lazPerf, synthRecords } from './helpers.js';

describe('complete LAZ files (laszip VLR + chunk table) decoded by laz-perf LASZip', () => {
  for (const pdrf of [0, 1, 2, 3, 6, 7, 8]) {
    it(`PDRF ${pdrf}: 120k points, chunk size 50k (3 chunks)`, async () => {
      const n = 120000;
      const { records, recordLength } = synthRecords(pdrf, n, { seed: pdrf, extraBytes: pdrf % 2 ? 3 : 0, channels: pdrf >= 6 ? [0, 1] : [0] });
      const enc = new LazEncoder(pdrf, recordLength, { chunkSize: 50000 });
      const file = buildLaz(enc, records, n);
      const d = decodeBytes(await lazPerf(), file);
      expect(d.count).toBe(n);
      expect(d.pdrf).toBe(pdrf);
      expect(d.recordLength).toBe(recordLength);
      expect(firstDiff(d.records, records)).toBe(-1);
    });
  }

  for (const pdrf of [1, 7]) {
    it(`PDRF ${pdrf}: variable chunk sizes (chunk size 0xFFFFFFFF, counts in the chunk table)`, async () => {
      const sizes = [1, 40000, 7, 33333, 2];
      const n = sizes.reduce((a, b) => a + b, 0);
      const { records, recordLength } = synthRecords(pdrf, n, { seed: 5 });
      const enc = new LazEncoder(pdrf, recordLength, { chunkSize: VARIABLE_CHUNK_SIZE });
      const file = buildLaz(enc, records, n, sizes);
      const d = decodeBytes(await lazPerf(), file);
      expect(d.count).toBe(n);
      expect(firstDiff(d.records, records)).toBe(-1);
    });
  }

  it('rejects non-full chunks with a fixed chunk size', () => {
    const enc = new LazEncoder(1, 28, { chunkSize: 10 });
    expect(() => enc.chunkTable([{ bytes: 100, points: 5 }, { bytes: 100, points: 10 }])).toThrow(/chunk 0/);
    expect(() => enc.compressChunk(new Uint8Array(28 * 11), 11)).toThrow(/exceeds/);
  });

  it('rejects waveform formats and bad record lengths', () => {
    for (const f of [4, 5, 9, 10]) expect(() => new LazEncoder(f, 100)).toThrow(`LAZ compression of point format ${f} is not supported`);
    expect(() => new LazEncoder(3, 30)).toThrow(/record length/);
  });

  it('laszip VLR layout', () => {
    const v = new LazEncoder(8, 41).laszipVlr();
    expect(v.userId).toBe('laszip encoded');
    expect(v.recordId).toBe(22204);
    expect(v.extended).toBe(false);
    const dv = new DataView(v.data.buffer, v.data.byteOffset, v.data.byteLength);
    expect(v.data.length).toBe(34 + 6 * 3);
    expect(dv.getUint16(0, true)).toBe(3); // layered chunked
    expect(dv.getUint32(12, true)).toBe(50000);
    expect(dv.getUint16(32, true)).toBe(3);
    expect([dv.getUint16(34, true), dv.getUint16(36, true), dv.getUint16(38, true)]).toEqual([10, 30, 3]);
    expect([dv.getUint16(40, true), dv.getUint16(42, true), dv.getUint16(44, true)]).toEqual([12, 8, 3]);
    expect([dv.getUint16(46, true), dv.getUint16(48, true), dv.getUint16(50, true)]).toEqual([14, 3, 3]);
    const v2 = new LazEncoder(3, 34).laszipVlr();
    const dv2 = new DataView(v2.data.buffer);
    expect(dv2.getUint16(0, true)).toBe(2);
    expect(dv2.getUint16(32, true)).toBe(3);
  });

  it('autzen_trim re-encoded as a whole LAZ file: byte-exact, ratio close to the original', async () => {
    const d = await decodeFile(`${DATA}/pdal/autzen_trim.laz`);
    const enc = new LazEncoder(d.pdrf, d.recordLength);
    const file = buildLaz(enc, d.records, d.count);
    const back = decodeBytes(await lazPerf(), file);
    expect(back.count).toBe(110000);
    expect(firstDiff(back.records, d.records)).toBe(-1);
    const ours = file.length / d.count;
    const orig = d.fileSize / d.count;
    console.log(`autzen_trim: ours ${ours.toFixed(3)} B/pt (${file.length} B) vs original LAZ ${orig.toFixed(3)} B/pt (${d.fileSize} B), LAS ${d.recordLength} B/pt`);
    expect(ours).toBeLessThan(orig * 1.02);
  });
});
