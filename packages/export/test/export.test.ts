/**
 * @vantage/export without the server: a waveform point format as LAZ (written without the wave packet, its
 * fields kept as extra bytes), an export that keeps reading its version while the dataset is re-ingested,
 * the extra-bytes naming rules, and the parsers' messages. (The HTTP route and the point-by-point comparisons
 * against the store: tests/export.test.ts.)
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile, standardDimensions } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { Store, type DatasetMeta, type LayerMeta } from '@vantage/store';
import { DatasetExport, exportSchema, parseBbox, parseClasses, parsePolygon, parseRanges } from '../src/index.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-export-unit-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

/** A small LAS of `n` points in format `pf`, every standard field set from the index. */
async function writeLas(file: string, pf: number, n: number, seed = 0): Promise<void> {
  const w = await createPointWriter(file, { pointFormat: pf, version: '1.4', scale: [0.01, 0.01, 0.01], offset: [1000, 2000, 0], crs: { epsg: 32632, source: 'geotiff' } });
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  const attributes: Record<string, any> = {};
  for (const d of standardDimensions(pf)) {
    const a = d.type === 'u64' ? new BigUint64Array(n) : new ({ u8: Uint8Array, i8: Int8Array, u16: Uint16Array, i16: Int16Array, u32: Uint32Array, i32: Int32Array, f32: Float32Array, f64: Float64Array } as any)[d.type](n);
    attributes[d.name] = a;
  }
  for (let i = 0; i < n; i++) {
    X[i] = (i * 37 + seed) % 5000; Y[i] = (i * 91) % 5000; Z[i] = i % 700;
    attributes.intensity[i] = i % 65536; attributes.returnNumber[i] = 1 + (i % 3); attributes.numberOfReturns[i] = 3;
    attributes.classification[i] = [1, 2, 6][i % 3]; attributes.pointSourceId[i] = 7;
    if (attributes.gpsTime) attributes.gpsTime[i] = 1e6 + i / 10;
    if (attributes.wavePacketIndex) {
      attributes.wavePacketIndex[i] = 1 + (i % 4); attributes.waveformOffset[i] = BigInt(i) * 256n + 60n;
      attributes.waveformSize[i] = 256; attributes.returnPointLocation[i] = i / 3; attributes.xt[i] = 0.5; attributes.yt[i] = -0.25; attributes.zt[i] = i / 1000;
    }
  }
  await w.writeChunk({ count: n, X, Y, Z, attributes });
  await w.close();
}

async function readAll(file: string) {
  const r = await openPointFile(file);
  const rows: string[] = [];
  const names = r.header.dimensions.map((d) => d.name);
  for await (const c of r.chunks({ maxPoints: 100_000 })) {
    for (let i = 0; i < c.count; i++) rows.push([c.X[i], c.Y[i], c.Z[i], ...names.map((nm) => String(c.attributes[nm]![i]))].join(' '));
  }
  const header = r.header;
  await r.close();
  return { rows: rows.sort(), names, header };
}

describe('DatasetExport', () => {
  it('writes a waveform format (4) as LAZ of format 1 with the wave packet fields as extra bytes, values kept', async () => {
    const src = path.join(tmp, 'wave.las');
    await writeLas(src, 4, 3000);
    const storeDir = path.join(tmp, 'wave-store');
    await ingest(storeDir, [src], { id: 'wave', workers: 1, maxLeafPoints: 1000 });
    const store = Store.open(storeDir);
    try {
      const out = path.join(tmp, 'wave.laz');
      const ex = await DatasetExport.open(store, 'wave', { format: 'laz' });
      try { await ex.writeFile(out); } finally { await ex.close(); }
      const a = await readAll(src), b = await readAll(out);
      expect(b.header.pointFormat).toBe(1);
      expect(b.header.laszip).toBeTruthy();
      expect(b.header.extraBytes.map((d) => d.name)).toEqual(['wavePacketIndex', 'waveformOffset', 'waveformSize', 'returnPointLocation', 'xt', 'yt', 'zt']);
      // The same columns under the same names, the same values.
      expect(b.names).toEqual(a.names);
      expect(b.rows).toEqual(a.rows);
      // As LAS the format stays 4.
      const las = path.join(tmp, 'wave-out.las');
      const ex2 = await DatasetExport.open(store, 'wave', { format: 'las' });
      try { await ex2.writeFile(las); } finally { await ex2.close(); }
      expect((await readAll(las)).header.pointFormat).toBe(4);
      expect((await readAll(las)).rows).toEqual(a.rows);
    } finally {
      store.close();
    }
  });

  it('keeps exporting the version it opened while the dataset is re-ingested (and its files removed)', async () => {
    const storeDir = path.join(tmp, 'reingest-store');
    const first = path.join(tmp, 'first.las'), second = path.join(tmp, 'second.las');
    await writeLas(first, 1, 4000, 0);
    await writeLas(second, 1, 1500, 5);
    await ingest(storeDir, [first], { id: 'site', workers: 1, maxLeafPoints: 500 });
    const store = Store.open(storeDir);
    try {
      const before = store.getDataset('site')!;
      const ex = await DatasetExport.open(store, 'site', { format: 'las' });
      await ingest(storeDir, [second], { id: 'site', workers: 1, maxLeafPoints: 500 });
      expect(store.getDataset('site')!.dir).not.toBe(before.dir);
      expect(fs.existsSync(store.layout.dataset(before.dir))).toBe(false);
      const parts: Uint8Array[] = [];
      const r = await ex.stream(async (b) => { parts.push(b.slice()); });
      await ex.close();
      expect(r.points).toBe(4000);
      const file = path.join(tmp, 'pinned.las');
      fs.writeFileSync(file, Buffer.concat(parts));
      expect((await readAll(file)).rows).toEqual((await readAll(first)).rows);
    } finally {
      store.close();
    }
  });
});

describe('extra-bytes names', () => {
  const meta = (dims: { name: string }[]): DatasetMeta => ({
    pointFormat: 6, crs: { source: 'none' }, dimensions: [...standardDimensions(6), ...dims.map((d) => ({ ...d, type: 'f32' as const, extra: true }))],
  } as unknown as DatasetMeta);
  const layer = (name: string, attrs: string[]): LayerMeta => ({ name, attributes: attrs.map((a) => ({ name: a, type: 'u8', noData: 255, min: 0, max: 1 })) } as unknown as LayerMeta);

  it('are <layer>.<attribute>, cut to 32 bytes, unique with ~2, ~3; outside printable ASCII as _', () => {
    const s = exportSchema(meta([{ name: 'height_above_ground' }]), [
      layer('ground', ['class', 'h\u00e9ight']),
      layer('a-very-long-layer-name-of-thirty', ['one', 'two', 'three']),
    ], 'laz');
    expect(s.extraBytes.map((d) => d.name)).toEqual([
      'height_above_ground', 'ground.class', 'ground.h_ight',
      'a-very-long-layer-name-of-thirty', 'a-very-long-layer-name-of-thir~2', 'a-very-long-layer-name-of-thir~3',
    ]);
    expect(s.extraBytes.every((d) => d.name.length <= 32)).toBe(true);
    expect(s.sources.slice(3).map((x) => x.from === 'layer' && x.attribute)).toEqual(['one', 'two', 'three']);
    expect(s.crs).toBeUndefined();
  });
});

describe('parsers', () => {
  it('accept the documented forms', () => {
    expect(parseBbox('1,2,3,4,5,6')).toEqual([1, 2, 3, 4, 5, 6]);
    expect(parseBbox(' -1.5 ,2e3,0,4,5e3,6 ')).toEqual([-1.5, 2000, 0, 4, 5000, 6]);
    expect(parsePolygon('0,0,1,0,0,1')).toEqual([0, 0, 1, 0, 0, 1]);
    expect(parseClasses('6,2,2')).toEqual([2, 6]);
    expect(parseRanges('intensity:100:2000;change-detection.distance:-0.5:1e3')).toEqual([
      { attribute: 'intensity', min: 100, max: 2000 }, { attribute: 'change-detection.distance', min: -0.5, max: 1000 },
    ]);
  });

  it('refuse the rest, naming the field and the problem', () => {
    expect(() => parseBbox('1,2,3')).toThrow('bbox: needs 6 numbers minx,miny,minz,maxx,maxy,maxz, got 3');
    expect(() => parseBbox('1,2,3,4,5,NaN')).toThrow('bbox: value 6 ("NaN") is not a finite number');
    expect(() => parseBbox('1,2,9,4,5,6')).toThrow('bbox: minz 9 exceeds maxz 6');
    expect(() => parsePolygon('0,0,1,1')).toThrow('polygon: needs at least 3 vertices x1,y1,x2,y2,x3,y3, got 2');
    expect(() => parsePolygon('0,0,1,1,2')).toThrow('polygon: needs x,y pairs, got 5 numbers (odd)');
    expect(() => parsePolygon(Array(20002).fill('1').join(','))).toThrow('polygon: has 10001 vertices, at most 10000 are accepted');
    expect(() => parseClasses('2,,6')).toThrow('classes: "" is not a class value (an integer 0-255)');
    expect(() => parseClasses('256')).toThrow('classes: "256" is not a class value');
    expect(() => parseClasses('-1')).toThrow('classes: "-1" is not a class value');
    expect(() => parseRanges('intensity:1')).toThrow('range: "intensity:1" is not attribute:min:max (e.g. intensity:100:2000)');
    expect(() => parseRanges('intensity::5')).toThrow('range: the bounds of intensity ("", "5") must be finite numbers');
    expect(() => parseRanges('a b:1:2')).toThrow('is not attribute:min:max');
    expect(() => parseRanges(Array(17).fill('x:1:2').join(';'))).toThrow('range: has 17 ranges, at most 16 are accepted');
  });
});
