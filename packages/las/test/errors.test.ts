import { describe, expect, it } from 'vitest';
import { readFileSync, writeFileSync, truncateSync } from 'node:fs';
import { mkdtempSync } from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { sharedData } from '../../../tests/data.ts';
import { LasError, openPointFile, readHeader } from '../src/index.ts';

const dir = mkdtempSync(path.join(os.tmpdir(), 'vantage-las-bad-'));
let seq = 0;
function craft(src: string, edit: (b: Buffer) => Buffer | void): string {
  const b = Buffer.from(readFileSync(sharedData(src)));
  const out = edit(b) ?? b;
  const p = path.join(dir, `bad-${seq++}${path.extname(src)}`);
  writeFileSync(p, out);
  return p;
}

/** Open + read everything; returns the error thrown. */
async function failure(p: string): Promise<LasError> {
  try {
    const r = await openPointFile(p);
    try {
      for await (const _ of r.chunks()) { /* drain */ }
    } finally {
      await r.close();
    }
  } catch (e) {
    expect(e).toBeInstanceOf(LasError);
    expect((e as LasError).file).toBe(p);
    return e as LasError;
  }
  throw new Error(`no error for ${p}`);
}

const MVK = 'pdal/mvk-thin.las'; // LAS 1.2, PDRF 1, 5 VLRs, 6280 points
const S14 = 'laspy/simple1_4.las'; // LAS 1.4 with one EVLR
const LAZ = 'pdal/autzen_trim.laz';
const COPC = 'pdal/lone-star.copc.laz';

function lazChunkTableOffset(b: Buffer): number { return Number(b.readBigInt64LE(b.readUInt32LE(96))); }

// Counts, VLR counts and bounds that lie are read with a warning (reallife.test.ts); these cannot be read.
const CASES: [string, () => string, string | RegExp, RegExp][] = [
  ['empty file', () => craft(MVK, () => Buffer.alloc(0)), 'signature', /not a LAS/],
  ['wrong signature', () => craft(MVK, (b) => { b.write('LASX', 0, 'latin1'); }), 'signature', /LASF/],
  ['truncated header', () => craft(MVK, (b) => b.subarray(0, 150)), 'header', /truncated/],
  ['truncated 1.4 header', () => craft(S14, (b) => b.subarray(0, 300)), /header/, /truncated/],
  ['header size too small', () => craft(MVK, (b) => { b.writeUInt16LE(100, 94); }), 'headerSize', /smaller/],
  ['unsupported version 1.9', () => craft(MVK, (b) => { b[25] = 9; }), 'version', /unsupported/],
  ['unsupported version 2.0', () => craft(MVK, (b) => { b[24] = 2; b[25] = 0; }), 'version', /unsupported/],
  ['unknown PDRF', () => craft(MVK, (b) => { b[104] = 11; }), 'pointFormat', /unknown/],
  ['record length too small', () => craft(MVK, (b) => { b.writeUInt16LE(20, 105); }), 'recordLength', /smaller than 28/],
  ['offset to point data beyond end', () => craft(MVK, (b) => { b.writeUInt32LE(b.length + 100, 96); }), 'offsetToPointData', /beyond/],
  ['EVLR start beyond the file', () => craft(S14, (b) => { b.writeBigUInt64LE(BigInt(b.length + 10), 235); }), 'evlrStart', /outside/],
  ['EVLR length lying', () => craft(S14, (b) => { b.writeBigUInt64LE(2n ** 40n, Number(b.readBigUInt64LE(235)) + 20); }), 'evlr[0]', /runs past/],
  ['compression bit without laszip VLR', () => craft(MVK, (b) => { b[104] |= 0x80; }), 'laszip VLR', /no "laszip encoded"/],
  ['LAZ: chunk table offset garbage', () => craft(LAZ, (b) => { b.writeBigInt64LE(12345n, b.readUInt32LE(96)); }), 'chunk table', /bad chunk table/],
  ['LAZ: chunk table offset past the end', () => craft(LAZ, (b) => { b.writeBigInt64LE(BigInt(b.length + 5), b.readUInt32LE(96)); }), 'chunk table', /bad chunk table/],
  ['LAZ: chunk table count lying', () => craft(LAZ, (b) => { b.writeUInt32LE(0x7fffffff, lazChunkTableOffset(b) + 4); }), 'chunk table', /bad chunk table/],
  ['LAZ: chunk table bytes corrupt', () => craft(LAZ, (b) => { b.fill(0xa5, lazChunkTableOffset(b) + 8); }), /chunk table|pointCount/, /chunk/],
  ['LAZ: truncated file', () => craft(LAZ, (b) => b.subarray(0, b.length - 200_000)), 'chunk table', /bad chunk table/],
  ['LAZ: point count lying', () => craft(LAZ, (b) => { b.writeUInt32LE(10_000_000, 107); }), 'pointCount', /chunk/],
  ['COPC: corrupt layered chunk header', () => craft(COPC, (b) => { const s = b.readUInt32LE(96) + 8 + 30; b.writeUInt32LE(123, s); }), /laz chunk 0/, /corrupt LAZ chunk/],
  ['LAZ: point format disagrees with the laszip items', () => craft('pdal/las_with_several_extra_byte_bloc.laz', (b) => { b[104] = 0x87; }), 'laszip VLR', /items POINT14 \+ RGBNIR14 \+ BYTE14 do not match point format 7/],
  ['LAZ: pointwise compressor with layered items', () => craft(COPC, (b) => { b.writeUInt16LE(1, b.indexOf('laszip encoded', 0, 'latin1') - 2 + 54); }), 'laszip VLR', /compressor 1 cannot hold point format 6/],
  ['COPC: layer sizes larger than the chunk', () => craft(COPC, (b) => { const s = b.readUInt32LE(96) + 8 + 30 + 4; b.writeUInt32LE(0x7fffffff, s); }), /laz chunk 0/, /layers claim \d+ bytes, the chunk holds \d+/],
  ['LAZ: unsupported item version', () => craft(LAZ, (b) => {
    // find the laszip VLR payload and set item 0's version to 1
    const i = b.indexOf('laszip encoded', 0, 'latin1');
    b.writeUInt16LE(1, i - 2 + 54 + 38);
  }), 'laszip VLR', /version 1/],
];

describe('bad files raise LasError (no crash, no hang, no huge allocation)', () => {
  for (const [name, make, field, problem] of CASES) {
    it(name, async () => {
      const p = make();
      const e = await failure(p);
      if (typeof field === 'string') expect(e.field).toBe(field); else expect(e.field).toMatch(field);
      expect(e.problem).toMatch(problem);
      expect(e.message).toContain(p);
    });
  }

  it('file truncated after open: truncated points while reading', async () => {
    const p = craft('pdal/autzen_trim.las', () => {});
    const r = await openPointFile(p);
    truncateSync(p, 1_000_000);
    let err: unknown;
    try { for await (const _ of r.records({ maxPoints: 10_000 })) { /* drain */ } } catch (e) { err = e; }
    await r.close();
    expect(err).toBeInstanceOf(LasError);
    expect((err as LasError).field).toBe('points');
    expect((err as LasError).problem).toMatch(/truncated points/);
  });

  it('readHeader validates too, and never fails on a garbage CRS', async () => {
    await expect(readHeader(craft(MVK, (b) => { b.write('XXXX', 0, 'latin1'); }))).rejects.toBeInstanceOf(LasError);
    const p = craft('pdal/autzen_trim_7.las', (b) => {
      const i = b.indexOf('PROJCS', 0, 'latin1');
      b.fill(0x5b, i, i + 200); // '[[[[…'
    });
    const h = await readHeader(p);
    expect(h.crs.source).toBe('wkt');
    expect(h.crs.warning).toMatch(/could not be parsed/);
    const bad = craft(MVK, (b) => { const i = b.indexOf('LASF_Projection', 0, 'latin1'); b.fill(0xff, i + 52, i + 52 + 40); });
    expect((await readHeader(bad)).crs).toBeDefined();
  });
});
