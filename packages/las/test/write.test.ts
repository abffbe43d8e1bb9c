import { describe, expect, it } from 'vitest';
import { existsSync, readFileSync, readdirSync } from 'node:fs';
import { mkdtemp } from 'node:fs/promises';
import os from 'node:os';
import path from 'node:path';
import { sharedData } from '../../../tests/data.ts';
import { createPointWriter, openPointFile, readHeader } from '../src/index.ts';
import { classCounts, readAll, sameArray } from './helpers.ts';

const tmpDir = () => mkdtemp(path.join(os.tmpdir(), 'vantage-las-'));

function hasLazEncoder(): boolean {
  const f = path.resolve(import.meta.dirname, '../../laz-encode/src/index.ts');
  return existsSync(f) && /export\s+(class\s+|\{[^}]*\b)LazEncoder\b/.test(readFileSync(f, 'utf8'));
}

async function rawRecords(p: string): Promise<Buffer> {
  const r = await openPointFile(p);
  const parts: Buffer[] = [];
  for await (const b of r.records()) parts.push(Buffer.from(b.data));
  await r.close();
  return Buffer.concat(parts);
}

describe('writer', () => {
  it('LAS → LAS round trip is byte-identical in the point records (records and chunks paths)', async () => {
    const dir = await tmpDir();
    for (const f of ['pdal/autzen_trim.las', 'pdal/autzen_trim_7.las', 'pdal/las_with_several_extra_byte_bloc.laz']) {
      const src = await openPointFile(sharedData(f));
      const h = src.header;
      const out = path.join(dir, path.basename(f).replace(/\.laz$/, '.las'));
      const w = await createPointWriter(out, {
        pointFormat: h.pointFormat, version: h.pointFormat <= 3 ? '1.2' : '1.4', scale: h.scale, offset: h.offset,
        extraBytes: h.extraBytes, crs: h.crs, vlrs: h.vlrs, generatingSoftware: 'vantage test',
      });
      expect(w.layout.recordLength).toBe(h.recordLength);
      let k = 0;
      for await (const b of src.records({ maxPoints: 30_000 })) {
        // alternate raw records and decoded chunks
        if (k++ % 2) await w.writeRecords(b.data, b.count);
        else await w.writeChunk((await import('../src/index.ts')).decodeRecords(h, b.data, b.count));
      }
      await src.close();
      const oh = await w.close();
      expect(readdirSync(dir).filter((n) => n.includes('.tmp-'))).toEqual([]);
      expect(oh.pointCount).toBe(h.pointCount);
      expect(oh.pointFormat).toBe(h.pointFormat);
      expect(oh.compressed).toBe(false);
      expect(oh.extraBytes.map((e) => e.name)).toEqual(h.extraBytes.map((e) => e.name));
      expect(oh.dimensions).toEqual(h.dimensions);
      expect(oh.crs.wkt).toBe(h.crs.wkt);
      if (h.crs.epsg) expect(oh.crs.epsg).toBe(h.crs.epsg);
      if (oh.versionMinor === 4 && oh.crs.wkt) expect(oh.globalEncoding & 16).toBe(16);
      for (let i = 0; i < 3; i++) {
        expect(oh.min[i]).toBeCloseTo(h.min[i]!, 6);
        expect(oh.max[i]).toBeCloseTo(h.max[i]!, 6);
      }
      if (h.pointsByReturn.some((v) => v)) expect(oh.pointsByReturn).toEqual(h.pointsByReturn);
      const a = await rawRecords(sharedData(f)), b = await rawRecords(out);
      expect(a.equals(b)).toBe(true);
    }
  });

  it('computes header bounds/counts, writes 1.4 PDRF 6 from a PDRF 1 source, EPSG as GeoTIFF keys', async () => {
    const dir = await tmpDir();
    const out = path.join(dir, 'mvk6.las');
    const src = await readAll(sharedData('pdal/mvk-thin.las'));
    const w = await createPointWriter(out, { pointFormat: 6, scale: src.header.scale, offset: src.header.offset, crs: { source: 'geotiff', epsg: 26995 } });
    await w.writeChunk(src.chunk);
    const h = await w.close();
    expect(h.versionMinor).toBe(4);
    expect(h.pointCount).toBe(6280);
    expect(h.crs.epsg).toBe(26995);
    const back = await readAll(out);
    expect(classCounts(back.chunk)).toEqual(classCounts(src.chunk));
    expect(sameArray(back.chunk.X, src.chunk.X)).toBe(true);
    expect(h.min[0]).toBeCloseTo(src.header.min[0], 6);
    expect(h.max[2]).toBeCloseTo(src.header.max[2], 6);
    expect(h.pointsByReturn.reduce((s, v) => s + v, 0)).toBe(6280);
    // legacy counts are 0 for PDRF 6+
    const raw = readFileSync(out);
    expect(raw.readUInt32LE(107)).toBe(0);
  });

  it('empty file, EVLRs, abort leaves nothing behind', async () => {
    const dir = await tmpDir();
    const out = path.join(dir, 'empty.las');
    const w = await createPointWriter(out, { pointFormat: 7, scale: [0.01, 0.01, 0.01], offset: [0, 0, 0],
      vlrs: [{ userId: 'test', recordId: 7, description: 'big', data: new Uint8Array(70_000).fill(3), extended: true }] });
    const h = await w.close();
    expect(h.pointCount).toBe(0);
    expect(h.evlrs.map((v) => [v.userId, v.recordId, v.data.length])).toEqual([['test', 7, 70_000]]);
    const r = await openPointFile(out);
    let n = 0;
    for await (const c of r.chunks()) n += c.count;
    await r.close();
    expect(n).toBe(0);
    const out2 = path.join(dir, 'aborted.las');
    const w2 = await createPointWriter(out2, { pointFormat: 0, scale: [1, 1, 1], offset: [0, 0, 0] });
    await w2.writeRecords(new Uint8Array(200), 10);
    await w2.abort();
    expect(readdirSync(dir).sort()).toEqual(['empty.las']);
    await expect(createPointWriter(path.join(dir, 'x.las'), { pointFormat: 6, version: '1.2', scale: [1, 1, 1], offset: [0, 0, 0] })).rejects.toThrow(/1\.2/);
  });

  it('LAZ output (via @vantage/laz-encode) reads back identically; LAS → LAZ → LAS is lossless', async () => {
    expect(hasLazEncoder()).toBe(true);
    const dir = await tmpDir();
    for (const f of ['pdal/autzen_trim.las', 'pdal/las_with_several_extra_byte_bloc.laz', 'pdal/lone-star.copc.laz']) {
      const src = await openPointFile(sharedData(f));
      const h = src.header;
      const out = path.join(dir, path.basename(f).replace(/(\.copc)?\.la[sz]$/, '.out.laz'));
      const w = await createPointWriter(out, { pointFormat: h.pointFormat, scale: h.scale, offset: h.offset, extraBytes: h.extraBytes, crs: h.crs });
      for await (const b of src.records()) await w.writeRecords(b.data, b.count);
      await src.close();
      const oh = await w.close();
      expect(oh.compressed).toBe(true);
      expect(oh.pointCount).toBe(h.pointCount);
      expect((await rawRecords(out)).equals(await rawRecords(sharedData(f)))).toBe(true);
      expect((await readHeader(out)).laszip).toBeDefined();
      // And back to LAS: the records are the original bytes.
      const back = out.replace(/\.laz$/, '.back.las');
      const lz = await openPointFile(out);
      const w2 = await createPointWriter(back, { pointFormat: h.pointFormat, scale: h.scale, offset: h.offset, extraBytes: h.extraBytes, crs: h.crs });
      for await (const b of lz.records()) await w2.writeRecords(b.data, b.count);
      await lz.close();
      expect((await w2.close()).compressed).toBe(false);
      expect((await rawRecords(back)).equals(await rawRecords(sharedData(f)))).toBe(true);
    }
  });
});

describe('writer with an external LAZ chunk compressor', () => {
  it.skipIf(!hasLazEncoder())('chunks compressed out of order by an async hook are written in order: the same file as in-line compression', async () => {
    const { LazEncoder } = await import('@vantage/laz-encode');
    const dir = await tmpDir();
    const src = sharedData('pdal/autzen_trim_7.las');
    const write = async (out: string, hook: boolean) => {
      const r = await openPointFile(src);
      const h = r.header;
      const enc = new LazEncoder(h.pointFormat, h.recordLength, { chunkSize: 7_000 });
      let calls = 0;
      const w = await createPointWriter(out, {
        pointFormat: h.pointFormat, scale: h.scale, offset: h.offset, crs: h.crs, lazChunkSize: 7_000, lazInflight: 3,
        creationDay: 1, creationYear: 2026,
        compressChunk: hook ? async (records, count) => {
          const delay = [15, 1, 8][calls++ % 3];
          await new Promise((res) => setTimeout(res, delay));
          return enc.compressChunk(records, count);
        } : undefined,
      });
      for await (const b of r.records({ maxPoints: 11_000 })) await w.writeRecords(b.data, b.count);
      await w.drain();
      await expect(w.writeRecords(new Uint8Array(h.recordLength), 1)).rejects.toThrow(/drained/);
      await w.close();
      await r.close();
      return calls;
    };
    const a = path.join(dir, 'inline.laz'), b = path.join(dir, 'hook.laz');
    await write(a, false);
    expect(await write(b, true)).toBeGreaterThan(10);
    expect(readFileSync(b).equals(readFileSync(a))).toBe(true);
    expect((await rawRecords(b)).equals(await rawRecords(src))).toBe(true);
  });
});
