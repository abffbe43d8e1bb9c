import { describe, expect, it } from 'vitest';
import { LazEncoder } from '../src/index.js';
import { DATA, decodeChunk, decodeFile, firstDiff, synthRecords } from './helpers.js';

function where(i: number, rl: number): string {
  return i < 0 ? 'equal' : `point ${Math.floor(i / rl)} byte ${i % rl}`;
}

describe('point-wise chunked v2 (PDRF 0-3) against laz-perf ChunkDecoder', () => {
  for (const pdrf of [0, 1, 2, 3]) {
    for (const extraBytes of [0, 7]) {
      for (const variant of ['realistic', 'extreme', 'constant'] as const) {
        it(`PDRF ${pdrf}, ${extraBytes} extra bytes, ${variant} synthetic`, async () => {
          const n = 30000;
          const { records, recordLength } = synthRecords(pdrf, n, {
            seed: 11 * pdrf + extraBytes,
            extraBytes,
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

  it('tiny chunks (1, 2, 3 points)', async () => {
    for (const pdrf of [0, 1, 2, 3]) {
      for (const n of [1, 2, 3]) {
        const { records, recordLength } = synthRecords(pdrf, n, { extraBytes: 2, seed: n });
        const enc = new LazEncoder(pdrf, recordLength);
        const back = await decodeChunk(pdrf, recordLength, enc.compressChunk(records, n), n);
        expect(firstDiff(back, records)).toBe(-1);
      }
    }
  });

  for (const [file, pdrf] of [
    ['pdal/autzen_trim.laz', 3],
    ['lidr/Megaplot.laz', 1],
    ['isprs/samp11-utm.laz', 0],
    ['lastools/fusa.laz', 1],
  ] as const) {
    it(`real records: ${file} (PDRF ${pdrf}), every 50k chunk byte-exact`, async () => {
      const d = await decodeFile(`${DATA}/${file}`);
      expect(d.pdrf).toBe(pdrf);
      const enc = new LazEncoder(d.pdrf, d.recordLength);
      let bytes = 0;
      for (let s = 0; s < d.count; s += 50000) {
        const n = Math.min(50000, d.count - s);
        const recs = d.records.subarray(s * d.recordLength, (s + n) * d.recordLength);
        const chunk = enc.compressChunk(recs, n);
        bytes += chunk.length;
        const back = await decodeChunk(d.pdrf, d.recordLength, chunk, n);
        expect(where(firstDiff(back, recs), d.recordLength)).toBe('equal');
      }
      // LASzip-level ratio: within 3 % of the original LAZ file (which also holds header + VLRs)
      expect(bytes).toBeLessThan(d.fileSize * 1.03);
    });
  }
});
