/**
 * Files as they are found in the wild: stale bounds, counts that lie, garbage header values, old pointwise
 * LAZ. Every file other readers (laspy, PDAL, LAStools) read is read here, with a warning naming the file
 * and the discrepancy; what cannot give coordinates is refused at the header.
 */
import { describe, expect, it } from 'vitest';
import { mkdtempSync, readFileSync, writeFileSync } from 'node:fs';
import { spawnSync } from 'node:child_process';
import os from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { sharedData } from '../../../tests/data.ts';
import { createPointWriter, LasError, openPointFile, readHeader, type PointFileReader } from '../src/index.ts';
import { patchF64, pointwiseFromSingleChunk, staleBoundsFile } from './fixtures.ts';

const dir = mkdtempSync(path.join(os.tmpdir(), 'vantage-las-real-'));
const here = path.dirname(fileURLToPath(import.meta.url));
const FIXTURES = path.resolve(here, '../../../tests/fixtures');
let seq = 0;
function craft(src: string, edit: (b: Buffer) => Buffer | void): string {
  const b = Buffer.from(readFileSync(src.startsWith('/') ? src : sharedData(src)));
  const p = path.join(dir, `real-${seq++}${path.extname(src)}`);
  writeFileSync(p, edit(b) ?? b);
  return p;
}

/** Every record of a file in one buffer, with the reader (for its warnings and bounds). */
async function readRecords(p: string): Promise<{ r: PointFileReader; data: Buffer; count: number }> {
  const r = await openPointFile(p);
  const parts: Buffer[] = [];
  let count = 0;
  try {
    for await (const b of r.records({ maxPoints: 1000 })) { parts.push(Buffer.from(b.data.slice(0, b.count * r.header.recordLength))); count += b.count; }
  } finally {
    await r.close();
  }
  return { r, data: Buffer.concat(parts), count };
}

async function refusal(p: string): Promise<LasError> {
  try {
    await readRecords(p);
  } catch (e) {
    expect(e).toBeInstanceOf(LasError);
    expect((e as LasError).message).toContain(p);
    return e as LasError;
  }
  throw new Error(`${p} was read`);
}

const MVK = 'pdal/mvk-thin.las'; // LAS 1.2, PDRF 1, 5 VLRs, 6280 points of 28 bytes

describe('header bounds that lie', () => {
  for (const ext of ['.las', '.laz']) {
    it(`a ${ext} file with low noise below the header's z minimum is read whole, with a warning and its true bounds`, async () => {
      const f = await staleBoundsFile(path.join(dir, `stale${ext}`), { chunk: 1000 });
      expect((await readHeader(f.path)).min[2]).toBe(f.headerZMin);
      const { r, count } = await readRecords(f.path);
      expect(count).toBe(f.points);
      const seen = r.seenBounds()!;
      expect(seen.min[2]).toBeCloseTo(f.lowestZ, 6);
      expect(seen.max[2]).toBeCloseTo(109.99, 6);
      expect(r.warnings).toHaveLength(1);
      expect(r.warnings[0]).toBe(`${f.path}: bounds: z min in header 100 is 41.2 above the lowest point (58.8): stale header bounds, the points are read all the same`);
    });
  }

  it('a corrupt LAZ chunk that laz-perf decodes to garbage is read without crash or hang (no bounds heuristic), and warned about', async () => {
    const p = craft('pdal/autzen_trim.laz', (b) => { const s = b.readUInt32LE(96) + 8 + 2000; for (let i = 0; i < 3000; i++) b[s + i] = (i * 73 + 11) & 0xff; });
    const { r, count } = await readRecords(p);
    expect(count).toBe(110000);
    expect(r.warnings.join('\n')).toMatch(/bounds: . (min|max) in header/);
  });

  it('NaN or infinite bounds: read, warned about, the true bounds come from the points', async () => {
    const p = craft(MVK, (b) => { b.writeDoubleLE(NaN, 179); b.writeDoubleLE(Infinity, 203); });
    const { r, count } = await readRecords(p);
    expect(count).toBe(6280);
    expect(r.warnings).toEqual([`${p}: bounds: the header bounds are unusable (min ${r.header.min.join(' ')}, max ${r.header.max.join(' ')}): the true bounds come from the points`]);
    const ref = await readRecords(sharedData(MVK));
    expect(r.seenBounds()).toEqual(ref.r.seenBounds());
    expect(ref.r.warnings).toEqual([]);
  });
});

describe('garbage header values are refused at the header, naming the field', () => {
  const CASES: [string, (b: Buffer) => void, string, RegExp][] = [
    ['NaN offset', (b) => { b.writeDoubleLE(NaN, 155); }, 'offset', /offset X is NaN/],
    ['infinite offset', (b) => { b.writeDoubleLE(-Infinity, 171); }, 'offset', /offset Z is -Infinity/],
    ['offset of 1e308', (b) => { b.writeDoubleLE(1e308, 163); }, 'offset', /offset Y 1e\+308 is too large for scale/],
    ['scale 0', (b) => { b.writeDoubleLE(0, 131); }, 'scale', /scale factor X is 0/],
    ['scale that overflows', (b) => { b.writeDoubleLE(1e300, 147); }, 'scale', /overflow/],
  ];
  for (const [name, edit, field, problem] of CASES) {
    it(name, async () => {
      const p = craft(MVK, edit);
      await expect(readHeader(p)).rejects.toMatchObject({ name: 'LasError', file: p, field, problem: expect.stringMatching(problem) });
      expect((await refusal(p)).field).toBe(field);
    });
  }
});

describe('counts and VLR counts that lie: read what is there, warn', () => {
  it('last record cut off (header count one more than the records present)', async () => {
    const p = craft(MVK, (b) => { b.writeUInt32LE(6281, 107); return b.subarray(0, b.length - 0); });
    const q = craft(MVK, (b) => { b.writeUInt32LE(6281, 107); return Buffer.concat([b, Buffer.alloc(11)]); });
    for (const [file, cut] of [[p, ''], [q, ' and 11 bytes of a cut-off record']] as const) {
      const { r, data, count } = await readRecords(file);
      expect(count).toBe(6280);
      expect(r.header.pointCount).toBe(6280);
      expect(r.header.headerPointCount).toBe(6281);
      expect(data.equals((await readRecords(sharedData(MVK))).data)).toBe(true);
      expect(r.warnings).toEqual([`${file}: pointCount: header says 6281 points but it holds only 6280 28-byte records after offset ${r.header.offsetToPointData}${cut} (truncated file?): reading the 6280 that are there`]);
    }
  });

  it('a truncated file and a lying huge count read the records that are there', async () => {
    for (const [edit, n] of [[(b: Buffer) => b.subarray(0, b.length - 1000), 6244], [(b: Buffer) => { b.writeUInt32LE(0xffffffff, 107); }, 6280]] as const) {
      const { r, count } = await readRecords(craft(MVK, edit));
      expect(count).toBe(n);
      expect(r.warnings[0]).toMatch(/pointCount: header says \d+ points but it holds only/);
    }
    const { r, count } = await readRecords(craft('laspy/simple1_4.las', (b) => { b.writeBigUInt64LE(2n ** 52n, 247); }));
    expect(count).toBe(22600);
    expect(r.warnings[0]).toMatch(/header says 4503599627370496 points but it holds only 22600/);
  });

  it('a header that says 1,065 points but holds none: 0 points and a warning (LAS and LAZ)', async () => {
    const las = craft(MVK, (b) => { const o = b.readUInt32LE(96); b.writeUInt32LE(1065, 107); return b.subarray(0, o); });
    const laz = craft('lidr/Megaplot.laz', (b) => { const o = b.readUInt32LE(96); b.writeUInt32LE(1065, 107); return b.subarray(0, o); });
    for (const p of [las, laz]) {
      const { r, count } = await readRecords(p);
      expect(count).toBe(0);
      expect(r.header.pointCount).toBe(0);
      expect(r.warnings).toHaveLength(1);
      expect(r.warnings[0]).toMatch(new RegExp(`^${p}: pointCount: header says 1065 points but (it holds none|the file holds no point data)`));
    }
  });

  it('a point count smaller than the data: the header count is read, the extra records are warned about', async () => {
    const p = craft(MVK, (b) => { b.writeUInt32LE(6000, 107); });
    const { r, count } = await readRecords(p);
    expect(count).toBe(6000);
    expect(r.warnings).toEqual([`${p}: pointCount: header says 6000 points but the file holds 6280 28-byte records after offset ${r.header.offsetToPointData}: the 280 extra records are ignored`]);
  });

  it('a VLR count larger than the VLRs that fit before the point data: the VLRs that fit are read', async () => {
    const CROP = 'pdal/4_6_crop.las'; // 2 VLRs (GeoTIFF keys), the point data right after them
    const p = craft(CROP, (b) => { b.writeUInt32LE(3, 100); });
    const { r, data } = await readRecords(p);
    expect(r.header.vlrs).toHaveLength(2);
    expect(r.header.crs.epsg).toBe(2903);
    expect(data.equals((await readRecords(sharedData(CROP))).data)).toBe(true);
    expect(r.warnings).toEqual([`${p}: vlr[2]: the header declares 3 VLRs, but the VLR header at 460 runs past the offset to point data 460: read the 2 that fit, ignored the rest`]);
    // a VLR whose payload runs past the point data: the ones before it are kept
    const q = craft(MVK, (b) => { let at = b.readUInt16LE(94); for (let k = 0; k < 2; k++) at += 54 + b.readUInt16LE(at + 20); b.writeUInt16LE(60000, at + 20); });
    const h = await readHeader(q);
    expect(h.vlrs).toHaveLength(2);
    expect(h.warnings[0]).toMatch(/vlr\[2\]: the header declares 5 VLRs, but the VLR of 60000 bytes/);
  });
});

describe('old LAZ: LASzip pointwise compressor (1), no chunk table', () => {
  it('pointwise item-version-2 data (one chunk, no chunk-table pointer) decodes to every point of the LAS source', async () => {
    const src = sharedData('pdal/autzen_trim.las');
    const chunked = path.join(dir, 'one-chunk.laz');
    const r0 = await openPointFile(src);
    const w = await createPointWriter(chunked, { pointFormat: 3, version: '1.2', scale: r0.header.scale, offset: r0.header.offset, lazChunkSize: 200_000, crs: r0.header.crs });
    for await (const b of r0.records()) await w.writeRecords(b.data, b.count);
    await r0.close();
    await w.close();
    const pointwise = path.join(dir, 'pointwise-v2.laz');
    pointwiseFromSingleChunk(chunked, pointwise);
    const h = await readHeader(pointwise);
    expect(h.laszip).toMatchObject({ compressor: 1, chunkSize: 0 });
    const got = await readRecords(pointwise);
    expect(got.r.lazChunks).toEqual([{ offset: h.offsetToPointData, bytes: h.fileSize - h.offsetToPointData, points: 110000 }]);
    expect(got.count).toBe(110000);
    expect(got.data.equals((await readRecords(src)).data)).toBe(true);
    expect(got.r.warnings).toEqual([]);
  });

  it('LASzip 1.x item version 1 (POINT10, GPSTIME11, RGB12): the points LASzip decodes, = autzen_trim.las', async () => {
    const got = await readRecords(path.join(FIXTURES, 'laszip-v1-pdrf3.laz'));
    expect(got.count).toBe(300);
    const ref = (await readRecords(sharedData('pdal/autzen_trim.las'))).data.subarray(0, 300 * 34);
    expect(got.data.equals(ref)).toBe(true);
  });

  it('LASzip 1.x item version 1 with extra bytes (BYTE): the records LASzip decodes', async () => {
    const got = await readRecords(path.join(FIXTURES, 'laszip-v1-pdrf1-eb3.laz'));
    const ref = await readRecords(path.join(FIXTURES, 'laszip-v1-pdrf1-eb3.las'));
    expect(got.count).toBe(100);
    expect(ref.count).toBe(100);
    // byte for byte what LASzip decodes (the first record is raw, so it is the source's)
    expect(got.data.equals(ref.data)).toBe(true);
    expect(got.data.subarray(0, 28).equals((await readRecords(sharedData(MVK))).data.subarray(0, 28))).toBe(true);
  });

  it('a version-1 stream that ends before its points is refused as corrupt, not read as zeros', async () => {
    const p = craft(path.join(FIXTURES, 'laszip-v1-pdrf3.laz'), (b) => b.subarray(0, b.length - 1500));
    const e = await refusal(p);
    expect(e.field).toBe('laz chunk 0');
    expect(e.problem).toMatch(/compressed stream of \d+ bytes ends before its 300 points/);
  });

  it('a chunked file of one chunk whose chunk table is missing is decoded sequentially, with a warning', async () => {
    const src = sharedData('pdal/mvk-thin.las');
    const chunked = path.join(dir, 'mvk-one-chunk.laz');
    const r0 = await openPointFile(src);
    const w = await createPointWriter(chunked, { pointFormat: 1, version: '1.2', scale: r0.header.scale, offset: r0.header.offset });
    for await (const b of r0.records()) await w.writeRecords(b.data, b.count);
    await r0.close();
    await w.close();
    const p = craft(chunked, (b) => { const t = Number(b.readBigInt64LE(b.readUInt32LE(96))); b.writeBigInt64LE(-1n, b.readUInt32LE(96)); return b.subarray(0, t); });
    const got = await readRecords(p);
    expect(got.count).toBe(6280);
    expect(got.data.equals((await readRecords(src)).data)).toBe(true);
    expect(got.r.warnings).toEqual([expect.stringMatching(new RegExp(`^${p}: chunk table: bad chunk table: .*the 6280 points fit one chunk: decoding it sequentially$`))]);
  });

  it('a chunk table claiming more points than LAZ can pack is refused (no hours of decoding garbage)', async () => {
    const p = craft(path.join(FIXTURES, 'laszip-v1-pdrf3.laz'), (b) => { b.writeUInt32LE(0xfffffff0, 107); });
    const e = await refusal(p);
    expect(e.field).toBe('pointCount');
    expect(e.problem).toMatch(/claims 4294967280 points in \d+ bytes, more than LAZ can pack/);
  });
});

describe("laz-perf's emscripten glue", () => {
  it('leaves no process handlers behind: an error after loading laz-perf prints one stack, not the minified glue, and exits 1', () => {
    const las = path.resolve(here, '../src/index.ts');
    for (const fail of ['throw new Error("boom after laz-perf")', 'Promise.reject(new Error("boom after laz-perf"))']) {
      const code = `const { getLazPerf } = await import(${JSON.stringify(las)}); await getLazPerf(); ` +
        `console.log('handlers', process.listenerCount('uncaughtException'), process.listenerCount('unhandledRejection')); setTimeout(() => { ${fail}; }, 0);`;
      const r = spawnSync(process.execPath, ['--import', 'tsx', '--input-type=module', '-e', code], { encoding: 'utf8', timeout: 60_000 });
      expect(r.stdout).toContain('handlers 0 0');
      expect(r.status).toBe(1);
      expect(r.stderr).toContain('boom after laz-perf');
      expect(r.stderr).not.toMatch(/ExitStatus|createLazPerf|HEAPU8/);
      expect(r.stderr.length).toBeLessThan(4000);
    }
  });
});
