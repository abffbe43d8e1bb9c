import { describe, expect, it } from 'vitest';
import { LazEncoder } from '../src/index.js';
import { DATA, decodeChunk, decodeFile, firstDiff, synthRecords } from './helpers.js';

function where(i: number, rl: number): string {
  return i < 0 ? 'equal' : `point ${Math.floor(i / rl)} byte ${i % rl}`;
}

describe('layered chunked v3 (PDRF 6-8) against laz-perf ChunkDecoder', () => {
  for (const pdrf of [6, 7, 8]) {
    for (const extraBytes of [0, 5]) {
      for (const channels of [[0], [2], [0, 1, 2, 3], [3, 1]]) {
        for (const variant of ['realistic', 'extreme', 'constant'] as const) {
          it(`PDRF ${pdrf}, ${extraBytes} extra bytes, channels ${channels.join(',')}, ${variant}`, async () => {
            const n = 20000;
            const { records, recordLength } = synthRecords(pdrf, n, {
              seed: 13 * pdrf + extraBytes + channels.length,
              extraBytes,
              channels,
              extreme: variant === 'extreme',
              constantAttrs: variant === 'constant',
            });
            const enc = new LazEncoder(pdrf, recordLength);
            const chunk = enc.compressChunk(records, n);
            expect(chunk.length).toBeLessThan(records.length);
            const back = await decodeChunk(pdrf, recordLength, chunk, n);
            expect(where(firstDiff(back, records), recordLength)).toBe('equal');
          });
        }
      }
    }
  }

  it('tiny chunks (1, 2, 3 points)', async () => {
    for (const pdrf of [6, 7, 8]) {
      for (const n of [1, 2, 3]) {
        const { records, recordLength } = synthRecords(pdrf, n, { extraBytes: 3, seed: n, channels: [1, 2] });
        const enc = new LazEncoder(pdrf, recordLength);
        const back = await decodeChunk(pdrf, recordLength, enc.compressChunk(records, n), n);
        expect(firstDiff(back, records)).toBe(-1);
      }
    }
  });

  for (const [file, pdrf, maxPoints] of [
    ['pdal/lone-star.copc.laz', 6, 200000],
    ['pdal/autzen_trim_7.las', 7, Infinity],
    ['laspy/simple1_4.las', 7, Infinity],
    ['pdal/las_with_several_extra_byte_bloc.laz', 8, 200000],
  ] as const) {
    it(`real records: ${file} (PDRF ${pdrf}), 50k chunks byte-exact`, async () => {
      const d = await decodeFile(`${DATA}/${file}`, maxPoints);
      expect(d.pdrf).toBe(pdrf);
      const enc = new LazEncoder(d.pdrf, d.recordLength);
      for (let s = 0; s < d.count; s += 50000) {
        const n = Math.min(50000, d.count - s);
        const recs = d.records.subarray(s * d.recordLength, (s + n) * d.recordLength);
        const back = await decodeChunk(d.pdrf, d.recordLength, enc.compressChunk(recs, n), n);
        expect(where(firstDiff(back, recs), d.recordLength)).toBe('equal');
      }
    });
  }
});
