import { describe, expect, it } from 'vitest';
import { readFileSync } from 'node:fs';
import { sharedData } from '../../../tests/data.ts';
import { getLazPerf, openPointFile, readHeader } from '../src/index.ts';
import { classCounts, readAll, sameArray } from './helpers.ts';

const MANIFEST: [string, number, number, number, Record<number, number> | undefined][] = [
  // file, points, version minor, pdrf, classes
  ['pdal/autzen_trim.las', 110000, 2, 3, { 1: 83893, 2: 26107 }],
  ['pdal/autzen_trim.laz', 110000, 2, 3, { 1: 83893, 2: 26107 }],
  ['pdal/autzen_trim_7.las', 110000, 4, 7, { 1: 83893, 2: 26107 }],
  ['pdal/las_with_several_extra_byte_bloc.laz', 697721, 4, 8, { 1: 3262, 2: 683023, 3: 960, 4: 873, 5: 9003, 6: 590, 65: 10 }],
  ['pdal/lone-star.laz', 518862, 1, 1, { 0: 518862 }],
  ['pdal/lone-star.copc.laz', 518862, 4, 6, { 0: 518862 }],
  ['pdal/4_6_crop.las', 23875, 2, 3, { 1: 14872, 2: 9003 }],
  ['pdal/mvk-thin.las', 6280, 2, 1, { 1: 129, 2: 1693, 4: 141, 5: 578, 9: 37, 12: 3702 }],
  ['pdal/autzen-thin.las', 10653, 2, 3, { 1: 7934, 2: 2719 }],
  ['laspy/simple1_4.las', 22600, 4, 7, { 0: 22600 }],
  ['laspy/vegetation_1_3.las', 10683, 3, 1, { 11: 10683 }],
  ['laspy/plane.laz', 28185, 2, 3, { 0: 28185 }],
  ['lidr/Megaplot.laz', 81590, 2, 1, { 1: 74201, 2: 7389 }],
  ['lidr/Topography.laz', 73403, 2, 1, { 1: 61347, 2: 8159, 9: 3897 }],
  ['isprs/samp11-utm.laz', 38010, 2, 0, { 2: 21786, 0: 38010 - 21786 }],
  ['isprs/CSite1_red2-utm.laz', 131622, 2, 0, undefined],
  ['lastools/fusa.laz', 277573, 1, 1, { 1: 17553, 2: 180868, 5: 37030, 6: 42122 }],
  ['lastools/house.laz', 57084, 2, 1, { 1: 3579, 2: 25545, 5: 20885, 6: 7075 }],
  ['lastools/lake.laz', 102622, 2, 1, { 1: 37375, 2: 27929, 3: 2690, 4: 3772, 5: 26934, 9: 3922 }],
  ['change/autzen-bmx-2010.las', 829, 4, 7, undefined],
  ['change/autzen-bmx-2023.las', 687, 4, 7, undefined],
];

describe('real files: counts, formats, classes, bounds', () => {
  for (const [file, points, minor, pdrf, classes] of MANIFEST) {
    it(file, async () => {
      const { header: h, chunk } = await readAll(sharedData(file));
      expect(h.pointCount).toBe(points);
      expect(chunk.count).toBe(points);
      expect(h.versionMajor).toBe(1);
      expect(h.versionMinor).toBe(minor);
      expect(h.pointFormat).toBe(pdrf);
      expect(h.compressed).toBe(file.endsWith('.laz'));
      if (classes) expect(classCounts(chunk)).toEqual(classes);
      // data bounds agree with the header (to half a grid step: headers store rounded reals)
      for (const [k, arr] of [chunk.X, chunk.Y, chunk.Z].entries()) {
        let lo = Infinity, hi = -Infinity;
        for (let i = 0; i < arr.length; i++) { const v = arr[i]!; if (v < lo) lo = v; if (v > hi) hi = v; }
        const tol = Math.abs(h.scale[k]!) * 0.51 + 1e-9 * Math.abs(h.max[k]!);
        if (file !== 'pdal/lone-star.laz') { // lone-star.laz's header bounds are a few grid steps loose
          expect(Math.abs(lo * h.scale[k]! + h.offset[k]! - h.min[k]!)).toBeLessThanOrEqual(tol);
        }
        expect(hi * h.scale[k]! + h.offset[k]!).toBeLessThanOrEqual(h.max[k]! + tol);
        expect(lo * h.scale[k]! + h.offset[k]!).toBeGreaterThanOrEqual(h.min[k]! - tol);
      }
      // points by return sum to the count (pre-1.4 files may leave them empty)
      const byRet = h.pointsByReturn.reduce((s, v) => s + v, 0);
      if (byRet) expect(byRet).toBeLessThanOrEqual(points);
      expect(h.dimensions.map((d) => d.name)).toEqual(Object.keys(chunk.attributes));
    });
  }
});

describe('same points in different encodings', () => {
  it('autzen_trim.las == autzen_trim.laz == autzen_trim_7.las', async () => {
    const las = await readAll(sharedData('pdal/autzen_trim.las'));
    const laz = await readAll(sharedData('pdal/autzen_trim.laz'));
    const l7 = await readAll(sharedData('pdal/autzen_trim_7.las'));
    for (const o of [laz, l7]) {
      expect(o.header.scale).toEqual(las.header.scale);
      expect(o.header.offset).toEqual(las.header.offset);
      expect(sameArray(o.chunk.X, las.chunk.X)).toBe(true);
      expect(sameArray(o.chunk.Y, las.chunk.Y)).toBe(true);
      expect(sameArray(o.chunk.Z, las.chunk.Z)).toBe(true);
    }
    // LAZ: every attribute of all 110,000 points
    expect(Object.keys(laz.chunk.attributes)).toEqual(Object.keys(las.chunk.attributes));
    for (const k of Object.keys(las.chunk.attributes)) expect(sameArray(laz.chunk.attributes[k]!, las.chunk.attributes[k]!), k).toBe(true);
    const same = ['intensity', 'returnNumber', 'numberOfReturns', 'scanDirectionFlag', 'edgeOfFlightLine', 'classification', 'synthetic',
      'keyPoint', 'withheld', 'userData', 'pointSourceId', 'gpsTime', 'red', 'green', 'blue'];
    for (const k of same) expect(sameArray(l7.chunk.attributes[k]!, las.chunk.attributes[k]!), k).toBe(true);
    // first point, spelled out
    const a = las.chunk.attributes;
    expect([las.chunk.X[0], las.chunk.Y[0], las.chunk.Z[0], a.intensity![0], a.classification![0], a.returnNumber![0], a.pointSourceId![0], a.red![0]])
      .toEqual([63717798, 84939395, 41119, 4, 1, 1, 7326, 84]);
    // scan angle: PDRF 3 rank in degrees vs PDRF 7 in 0.006° units
    const s3 = a.scanAngle as Int16Array, s7 = l7.chunk.attributes.scanAngle as Int16Array;
    for (let i = 0; i < 1000; i++) expect(Math.abs(s7[i]! * 0.006 - s3[i]!)).toBeLessThan(1);
  });

  it('streaming LAZ reader equals laz-perf whole-file LASZip decode (autzen_trim.laz, las_with_several_extra_byte_bloc.laz)', async () => {
    const m = await getLazPerf();
    // The reader calls ChunkDecoder.getPoint's invoker directly (LASZip below goes through embind): the
    // fast path must be found in the installed laz-perf, or decoding silently falls back to the slower glue.
    expect(typeof m.rawGetPoint).toBe('function');
    for (const f of ['pdal/autzen_trim.laz', 'pdal/las_with_several_extra_byte_bloc.laz']) {
      const file = readFileSync(sharedData(f));
      const ptr = m._malloc(file.length);
      m.HEAPU8.set(file, ptr);
      const z = new m.LASZip();
      z.open(ptr, file.length);
      const r = await openPointFile(sharedData(f));
      const rl = r.header.recordLength;
      const pt = m._malloc(rl);
      let n = 0;
      try {
        for await (const b of r.records()) {
          const ref = new Uint8Array(b.count * rl);
          for (let i = 0; i < b.count; i++, n++) {
            z.getPoint(pt);
            ref.set(m.HEAPU8.subarray(pt, pt + rl), i * rl);
          }
          if (!Buffer.from(ref).equals(Buffer.from(b.data.buffer, b.data.byteOffset, b.data.byteLength))) throw new Error(`${f}: batch ending at ${n} differs`);
        }
      } finally {
        z.delete(); m._free(ptr); m._free(pt);
        await r.close();
      }
      expect(n).toBe(r.header.pointCount);
    }
  });

  it('lone-star COPC and LAZ hold the same points (COPC is in octree order)', async () => {
    const laz = await readAll(sharedData('pdal/lone-star.laz'));
    const copc = await readAll(sharedData('pdal/lone-star.copc.laz'));
    expect(copc.header.copc).toBe(true);
    expect(laz.header.copc).toBe(false);
    expect(copc.header.laszip!.chunkSize).toBe(0xffffffff); // variable-size chunks
    expect(copc.chunk.count).toBe(laz.chunk.count);
    expect(copc.header.scale).toEqual(laz.header.scale);
    // same grid, different offsets: shift LAZ integers onto the COPC grid
    const sh = [0, 1, 2].map((k) => Math.round((laz.header.offset[k]! - copc.header.offset[k]!) / laz.header.scale[k]!));
    // gps time is 0 everywhere, so compare after sorting by (X, Y, Z, intensity)
    const cols = (c: typeof laz.chunk, d: number[]) => [c.X.map((v) => v + d[0]!), c.Y.map((v) => v + d[1]!), c.Z.map((v) => v + d[2]!),
      c.attributes.intensity!, c.attributes.returnNumber!, c.attributes.numberOfReturns!, c.attributes.userData!, c.attributes.pointSourceId!] as ArrayLike<number>[];
    const sorted = (cs: ArrayLike<number>[]) => {
      const idx = Uint32Array.from({ length: cs[0]!.length }, (_, i) => i);
      idx.sort((i, j) => { for (let k = 0; k < 4; k++) { const d = cs[k]![i]! - cs[k]![j]!; if (d) return d; } return 0; });
      return cs.map((col) => Float64Array.from(idx, (i) => col[i]!));
    };
    const A = sorted(cols(laz.chunk, sh)), B = sorted(cols(copc.chunk, [0, 0, 0]));
    for (let k = 0; k < A.length; k++) expect(sameArray(A[k]!, B[k]!), `column ${k}`).toBe(true);
  });
});

describe('ranges of a file, for parallel readers', () => {
  it('pointRange parts of a LAS file concatenate to the whole; bad ranges are refused', async () => {
    const r = await openPointFile(sharedData('pdal/autzen_trim.las'));
    try {
      const rl = r.header.recordLength;
      const whole: Uint8Array[] = [];
      for await (const b of r.records()) whole.push(b.data.subarray(0, b.count * rl));
      const cuts = [0, 1, 33_333, 33_334, 99_999, 110_000];
      const parts: Uint8Array[] = [];
      for (let i = 0; i + 1 < cuts.length; i++) {
        for await (const b of r.records({ pointRange: [cuts[i], cuts[i + 1]], maxPoints: 10_000 })) parts.push(b.data.subarray(0, b.count * rl));
      }
      expect(Buffer.concat(parts).equals(Buffer.concat(whole))).toBe(true);
      expect(() => r.records({ pointRange: [5, 110_001] })).toThrow(/not a range of the file's 110000 points/);
      expect(() => r.records({ pointRange: [7, 3] })).toThrow(/pointRange/);
      expect(() => r.records({ lazChunkRange: [0, 1] })).toThrow(/only for LAZ/);
    } finally { await r.close(); }
    const z = await openPointFile(sharedData('pdal/autzen_trim.laz'));
    try {
      expect(() => z.records({ pointRange: [0, 10] })).toThrow(/only for uncompressed LAS/);
    } finally { await z.close(); }
  });
});

describe('reused batch buffers', () => {
  for (const file of ['pdal/autzen_trim.las', 'pdal/autzen_trim.laz']) {
    it(`gives the same records through one shared buffer: ${file}`, async () => {
      const r = await openPointFile(sharedData(file));
      try {
        const rl = r.header.recordLength;
        const fresh: Buffer[] = [];
        for await (const b of r.records({ maxPoints: 7_000 })) fresh.push(Buffer.from(b.data.subarray(0, b.count * rl)));
        const copies: Buffer[] = [];
        const buffers = new Set<ArrayBufferLike>();
        for await (const b of r.records({ maxPoints: 7_000, reuse: true })) {
          copies.push(Buffer.from(b.data.subarray(0, b.count * rl))); // valid until the next batch: copy now
          buffers.add(b.data.buffer);
        }
        expect(Buffer.concat(copies).equals(Buffer.concat(fresh))).toBe(true);
        expect(copies.length).toBeGreaterThan(5);
        expect(buffers.size).toBeLessThanOrEqual(2); // LAZ: grows once if a later chunk is larger
      } finally { await r.close(); }
    });
  }
});

describe('CRS', () => {
  it('GeoTIFF EPSG codes', async () => {
    expect((await readHeader(sharedData('pdal/mvk-thin.las'))).crs).toMatchObject({ source: 'geotiff', epsg: 26995 });
    expect((await readHeader(sharedData('isprs/samp11-utm.laz'))).crs).toMatchObject({ source: 'geotiff', epsg: 32632 });
    expect((await readHeader(sharedData('lidr/Megaplot.laz'))).crs.epsg).toBe(26917);
    expect((await readHeader(sharedData('lidr/Topography.laz'))).crs.epsg).toBe(2949);
    expect((await readHeader(sharedData('lastools/fusa.laz'))).crs.epsg).toBe(32754);
    const c46 = (await readHeader(sharedData('pdal/4_6_crop.las'))).crs;
    expect(c46).toMatchObject({ source: 'geotiff', epsg: 2903 });
  });
  it('plane.laz: user-defined GeoTIFF keys, no EPSG', async () => {
    const c = (await readHeader(sharedData('laspy/plane.laz'))).crs;
    expect(c.source).toBe('geotiff');
    expect(c.epsg).toBeUndefined();
    expect(c.geoKeys!.find((k) => k.id === 3072)?.value).toBe(32767);
    expect(c.geoKeys!.find((k) => k.id === 2049)?.value).toMatch(/GRS 1980/);
  });
  it('WKT: simple1_4 (EVLR, geographic), autzen, Lambert-93 WKT2, compound', async () => {
    const s = (await readHeader(sharedData('laspy/simple1_4.las')));
    expect(s.evlrs.length).toBe(1);
    expect(s.crs.source).toBe('wkt');
    expect(s.crs.wkt).toMatch(/^GEOGCS\[.*WGS/);
    const a = (await readHeader(sharedData('pdal/autzen_trim.las'))).crs;
    expect(a.source).toBe('wkt');
    expect(a.wkt).toMatch(/HARN.*Lambert/);
    const l93 = (await readHeader(sharedData('pdal/las_with_several_extra_byte_bloc.laz'))).crs;
    expect(l93).toMatchObject({ source: 'wkt', epsg: 2154 });
    expect(l93.warning).toBeUndefined();
    const bmx = (await readHeader(sharedData('change/autzen-bmx-2010.las'))).crs;
    expect(bmx.wkt).toMatch(/^COMPD_CS/);
    expect(bmx.epsg).toBeGreaterThan(0);
    expect(bmx.verticalEpsg).toBeGreaterThan(0);
  });
  it('lone-star.laz: EPSG:4326 with UTM-like coordinates gets a warning', async () => {
    const c = (await readHeader(sharedData('pdal/lone-star.laz'))).crs;
    expect(c.epsg).toBe(4326);
    expect(c.source).toBe('geotiff');
    expect(c.warning).toMatch(/geographic/);
    const copc = (await readHeader(sharedData('pdal/lone-star.copc.laz'))).crs;
    expect(copc.wkt).toMatch(/^GEOCCS/);
    expect(copc.warning).toMatch(/geocentric/);
  });
  it('no CRS', async () => {
    expect((await readHeader(sharedData('pdal/autzen-thin.las'))).crs).toEqual({ source: 'none' });
  });
});

describe('extra bytes', () => {
  it('las_with_several_extra_byte_bloc: two LASF_Spec/4 VLRs, typed dims', async () => {
    const h = await readHeader(sharedData('pdal/las_with_several_extra_byte_bloc.laz'));
    expect(h.recordLength).toBe(41);
    expect(h.extraBytes.map((e) => [e.name, e.dataType])).toEqual([['Deviation', 3], ['confidence', 1]]);
    const extra = h.dimensions.filter((d) => d.extra);
    expect(extra.map((d) => [d.name, d.type])).toEqual([['Deviation', 'u16'], ['confidence', 'u8']]);
    expect(extra[0]!.noData).toBe(0);
    expect(h.dimensions.map((d) => d.name)).toContain('nir');
    const r = await openPointFile(h.path);
    for await (const c of r.chunks()) {
      expect(c.attributes.Deviation).toBeInstanceOf(Uint16Array);
      expect(c.attributes.confidence).toBeInstanceOf(Uint8Array);
      expect(c.attributes.Deviation![0]).toBe(3840);
      break;
    }
    await r.close();
  });
  it('a non-LASF_Spec record 4 (mvk-thin NIIRS10/4) is not taken as extra bytes', async () => {
    const h = await readHeader(sharedData('pdal/mvk-thin.las'));
    expect(h.extraBytes).toEqual([]);
    expect(h.dimensions.some((d) => d.extra)).toBe(false);
  });
});

describe('readHeader', () => {
  it('gives the same header as openPointFile, fast', async () => {
    const t = performance.now();
    const h = await readHeader(sharedData('pdal/las_with_several_extra_byte_bloc.laz'));
    expect(performance.now() - t).toBeLessThan(1000);
    const r = await openPointFile(h.path);
    expect(r.header).toEqual(h);
    expect(r.lazChunks!.length).toBe(14);
    await r.close();
    expect(h.pointsByReturn).toHaveLength(15);
    expect(h.systemIdentifier.length).toBeGreaterThanOrEqual(0);
  });
});
