/**
 * Context rasters of stored datasets end to end: pipelines/context.json through the CLI on a generated scene
 * (DTM against the scene's true ground), the classifier's layer as ground source and stale detection,
 * atomic replacement, bad input (no ground points, no RGB: one clear line, nothing stored), and the routes
 * with the dataset's rights (listing, GeoTIFF read back by geotiff.js, XYZ PNG pixels, terrain heights).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { fromArrayBuffer } from 'geotiff';
import proj4 from 'proj4';
import sharp from 'sharp';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { buildRasters, readRasterIndex } from '@vantage/rasters';
import { describeScene, generateScene, sceneTruth } from '@vantage/scene';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { Store } from '@vantage/store';
import { vantage, writeLayer } from './export-fixture.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-rasters-'));
const storeDir = path.join(tmp, 'store');
const SCENE = { points: 150_000, seed: 21 };
let store: Store;

/** The scene as a LAS file: `pointFormat` 7 (RGB) or 6 (none); `classes` rewrites the classification. */
async function writeScene(file: string, opts: { points: number; seed: number }, pointFormat = 7, classes?: (c: number) => number): Promise<void> {
  const sc = describeScene(opts);
  const w = await createPointWriter(file, { pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) {
    if (classes) { const a = c.attributes.classification as Uint8Array; for (let i = 0; i < a.length; i++) a[i] = classes(a[i]); }
    await w.writeChunk(c);
  }
  await w.close();
}

/** `vantage run pipelines/context.json` on a dataset of the test store. */
const context = (id: string, ...sets: string[]) =>
  vantage('run', 'pipelines/context.json', '--set', `read.dataset=${id}`, '--set', `read.store=${storeDir}`, '--set', `write.store=${storeDir}`, ...sets.flatMap((s) => ['--set', s]));

/** A stored raster read back by geotiff.js. */
async function readTif(buf: Buffer): Promise<{ data: Float32Array | Uint8Array; origin: number[]; res: number[]; nodata: number | null; keys: Record<string, unknown>; width: number; height: number }> {
  const img = await (await fromArrayBuffer(buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.length) as ArrayBuffer)).getImage();
  const data = (await img.readRasters({ interleave: true })) as unknown as Float32Array | Uint8Array;
  return { data, origin: img.getOrigin(), res: img.getResolution(), nodata: img.getGDALNoData(), keys: img.getGeoKeys() as Record<string, unknown>, width: img.getWidth(), height: img.getHeight() };
}
const storedTif = (id: string, name: string): Buffer => {
  const meta = store.getDataset(id)!;
  const e = readRasterIndex(store, meta).products.find((p) => p.name === name)!;
  return fs.readFileSync(path.join(storeDir, 'datasets', meta.dir, 'rasters', `${e.name}@${e.version}`, e.file));
};

beforeAll(async () => {
  await writeScene(path.join(tmp, 'site.las'), SCENE);
  await ingest(storeDir, [path.join(tmp, 'site.las')], { id: 'site', workers: 1 });
  // No colours (PDRF 6), and a copy without any ground point.
  await writeScene(path.join(tmp, 'grey.las'), { points: 20_000, seed: 4 }, 6);
  await ingest(storeDir, [path.join(tmp, 'grey.las')], { id: 'grey', workers: 1 });
  await writeScene(path.join(tmp, 'noground.las'), { points: 20_000, seed: 4 }, 7, (c) => (c === 2 ? 1 : c));
  await ingest(storeDir, [path.join(tmp, 'noground.las')], { id: 'noground', workers: 1 });
  store = Store.open(storeDir, { create: false });
}, 240_000);
afterAll(() => {
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

describe('pipelines/context.json on a stored dataset', () => {
  it('builds DTM, DSM and ortho from class 2; the DTM matches the scene\'s true ground (RMSE < 0.10 m)', async () => {
    const r = context('site');
    expect(r.code, r.stderr).toBe(0);
    const meta = store.getDataset('site')!;
    const index = readRasterIndex(store, meta);
    expect(index.products.map((p) => p.name)).toEqual(['dsm', 'dtm', 'ortho']);
    const dtmEntry = index.products.find((p) => p.name === 'dtm')!;
    expect(dtmEntry.ground).toEqual({ ground: 'class2', auto: true });
    // ~9 points/m²: spacing 1/3 m, cells of twice that, rounded: 0.5 m.
    expect(dtmEntry.resolution).toBe(0.5);
    const dtm = await readTif(storedTif('site', 'dtm'));
    expect(dtm.keys.ProjectedCSTypeGeoKey).toBe(32632);
    expect(dtm.nodata).toBe(-9999);
    expect(dtm.origin.slice(0, 2)).toEqual([dtmEntry.x0, dtmEntry.y1]);
    const truth = sceneTruth(SCENE);
    let se = 0, n = 0, worst = 0;
    const z = dtm.data as Float32Array;
    for (let j = 0; j < dtm.height; j++) {
      for (let i = 0; i < dtm.width; i++) {
        const v = z[j * dtm.width + i];
        if (v === -9999) continue;
        const x = dtmEntry.x0 + (i + 0.5) * 0.5, y = dtmEntry.y1 - (j + 0.5) * 0.5;
        if (truth.isWater(x, y)) continue; // the lake's bed is not seen by the scanner
        const d = v - truth.groundZ(x, y);
        se += d * d; n++; worst = Math.max(worst, Math.abs(d));
      }
    }
    // Measured: RMSE 0.024 m over ~99 % of the cells (worst cell 0.2 m, under a building's edge).
    expect(n).toBeGreaterThan(0.9 * dtm.width * dtm.height);
    expect(Math.sqrt(se / n)).toBeLessThan(0.1);
    expect(worst).toBeLessThan(1);
    // DSM ≥ DTM everywhere both have a value.
    const dsm = (await readTif(storedTif('site', 'dsm'))).data as Float32Array;
    let below = 0;
    for (let k = 0; k < z.length; k++) if (z[k] !== -9999 && dsm[k] !== -9999 && dsm[k] < z[k]) below++;
    expect(below).toBe(0);
    const ortho = await readTif(storedTif('site', 'ortho'));
    expect(ortho.data.length).toBe(ortho.width * ortho.height * 4);
  }, 120_000);

  it('ground from the classifier\'s "classes" layer once it exists: older rasters are stale until rebuilt', async () => {
    const meta = store.getDataset('site')!;
    // The layer the classifier would write: here the file's own classes, so the DTM stays checkable.
    const cls = new Map<string, Uint8Array>();
    const classOf = (i: number, key: string): number => {
      if (!cls.has(key)) cls.set(key, store.readNodePoints('site', store.node('site', key)!).attributes.classification as Uint8Array);
      return cls.get(key)![i]!;
    };
    await writeLayer(store, 'site', 'classes', [{ name: 'classification', type: 'u16', value: classOf }], 99);
    const srv = await server();
    try {
      const list = await (await srv.get('/api/datasets/site/rasters')).json();
      expect(list.rasters.every((r: { stale: boolean }) => r.stale)).toBe(true);
      const before = readRasterIndex(store, meta).products.map((p) => p.version);
      const lines: string[] = [];
      const r = await buildRasters({ store, dataset: 'site', products: ['dtm'], log: (l) => lines.push(l) });
      expect(lines[0]).toMatch(/^dtm: \d+ × \d+ cells of 0.5 units, .* built in [\d.]+ s/);
      expect(r.entries[0]!.ground).toMatchObject({ ground: 'layer:classes', auto: true, layerVersion: store.getLayer('site', 'classes')!.version });
      const after = await (await srv.get('/api/datasets/site/rasters')).json();
      expect(after.source).toEqual({ ground: 'layer:classes' });
      const byName = Object.fromEntries(after.rasters.map((x: { name: string }) => [x.name, x]));
      expect(byName.dtm.stale).toBe(false);
      expect(byName.dtm.version).not.toBe(before[1]);
      // Products not rebuilt are kept as they were (and still stale).
      expect(byName.dsm.version).toBe(before[0]);
      expect(byName.dsm.stale).toBe(true);
      // The pipeline node reads the same layer through the reader's stream order: the same DTM, value for value.
      const lib = (await readTif(storedTif('site', 'dtm'))).data;
      const r2 = context('site', 'write.ground=layer:classes', 'write.products=["dtm"]');
      expect(r2.code, r2.stderr).toBe(0);
      expect(readRasterIndex(store, meta).products.find((p) => p.name === 'dtm')!.ground).toEqual({ ground: 'layer:classes', layerVersion: store.getLayer('site', 'classes')!.version });
      expect(Buffer.from((await readTif(storedTif('site', 'dtm'))).data.buffer).equals(Buffer.from(lib.buffer))).toBe(true);
    } finally {
      await srv.close();
    }
  }, 120_000);

  it('no ground points: one clear line, the stored rasters untouched, no work folder left', async () => {
    // A named layer without class 2.
    await writeLayer(store, 'site', 'flat', [{ name: 'classification', type: 'u16', value: () => 1 }], 99);
    const meta = store.getDataset('site')!;
    const before = JSON.stringify(readRasterIndex(store, meta));
    const r = context('site', 'write.ground=layer:flat');
    expect(r.code).not.toBe(0);
    expect(r.stderr).toMatch(/dataset "site" has no ground points \(class 2 in the classification of layer "flat"\): a DTM needs them/);
    expect(r.stderr).not.toMatch(/\n\s+at /);
    expect(JSON.stringify(readRasterIndex(store, meta))).toBe(before);
    expect(fs.readdirSync(path.join(storeDir, 'tmp')).filter((n) => n.endsWith('-rasters'))).toEqual([]);
    // The file's own classes without ground: the same, nothing stored.
    const ng = context('noground');
    expect(ng.code).not.toBe(0);
    expect(ng.stderr).toMatch(/dataset "noground" has no ground points \(class 2 in its points\)/);
    expect(readRasterIndex(store, store.getDataset('noground')!).products).toEqual([]);
    // A layer that is not there, a ground option that means nothing.
    expect(context('site', 'write.ground=layer:nolayer').stderr).toMatch(/ground: dataset "site" has no layer "nolayer" \(layers: classes, flat\)/);
    expect(context('site', 'write.ground=dirt').stderr).toMatch(/ground is "auto", "class2" or "layer:<name>"/);
  }, 120_000);

  it('a file instead of a stored dataset: refused at open with one line', () => {
    const r = vantage('run', 'pipelines/context.json', '--set', `read.path=${path.join(tmp, 'grey.las')}`, '--set', `write.store=${storeDir}`);
    expect(r.code).not.toBe(0);
    expect(r.stderr).toMatch(/writers.rasters stores rasters beside a stored dataset: its input must come from readers.dataset, but it comes from the file .*grey.las/);
    expect(r.stderr).not.toMatch(/\n\s+at /);
  }, 60_000);

  it('no RGB: an orthophoto is refused before anything is read; "auto" builds DTM and DSM only', () => {
    const r = context('grey', 'write.products=["ortho"]');
    expect(r.code).not.toBe(0);
    expect(r.stderr).toMatch(/products: dataset "grey" has no RGB colours \(point format 6\): an orthophoto needs them/);
    expect(readRasterIndex(store, store.getDataset('grey')!).products).toEqual([]);
    const ok = context('grey');
    expect(ok.code, ok.stderr).toBe(0);
    expect(readRasterIndex(store, store.getDataset('grey')!).products.map((p) => p.name)).toEqual(['dsm', 'dtm']);
  }, 120_000);
});

/** A server on the test store: "owner" owns the private "site", "other" is another user. */
async function server(): Promise<{ get(p: string, who?: 'owner' | 'other' | 'anonymous', headers?: Record<string, string>): Promise<Response>; close(): Promise<void> }> {
  const vs: VantageServer = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [], pipelineThreads: 1 });
  const srv: RunningServer = await vs.listen(0, '127.0.0.1');
  const tokens: Record<string, string> = {};
  for (const name of ['owner', 'other']) {
    const u = (await vs.access.users.byName(name)) ?? await vs.access.users.create({ username: name, password: `${name} password 42`, role: 'user' });
    tokens[name] = (await vs.access.users.createToken(u.id, 'test')).token;
    if (name === 'owner') await vs.access.datasets.set('site', { owner: u.id, public: false });
  }
  await vs.access.datasets.set('noground', { public: true });
  return {
    get: (p, who = 'owner', headers = {}) => fetch(`${srv.url}${p}`, { headers: { ...(who === 'anonymous' ? {} : { authorization: `Bearer ${tokens[who]}` }), ...headers } }),
    close: () => srv.close(),
  };
}

describe('raster routes', () => {
  it('list, GeoTIFF, XYZ tiles and terrain with the dataset\'s rights', async () => {
    // Every product again, from the layer's classes.
    const built = await buildRasters({ store: storeDir, dataset: 'site' });
    expect(built.entries.map((e) => e.name)).toEqual(['dtm', 'dsm', 'ortho']);
    const srv = await server();
    try {
      // Others: the same 404 as for no dataset, on every route.
      const list = await (await srv.get('/api/datasets/site/rasters')).json();
      const by = Object.fromEntries(list.rasters.map((x: { name: string }) => [x.name, x])) as Record<string, any>;
      const paths = [
        '/api/datasets/site/rasters', '/api/datasets/site/rasters/dtm.tif',
        by.ortho.tiles.replace('{z}/{x}/{y}', '19/0/0'), by.dtm.terrain.replace('{z}/{x}/{y}', '0/0/0'),
      ];
      for (const who of ['other', 'anonymous'] as const) {
        for (const p of paths) {
          const r = await srv.get(p, who);
          expect(r.status, `${who} ${p}`).toBe(404);
          expect((await r.json()).error.code).toBe('dataset_not_found');
        }
      }
      // A dataset without rasters: an empty list, not a 404.
      expect(await (await srv.get('/api/datasets/noground/rasters', 'owner')).json()).toEqual({ rasters: [] });
      const dtm = by.dtm;
      expect(dtm).toMatchObject({ name: 'dtm', crs: 'EPSG:32632', resolution: 0.5, geotiff: '/api/datasets/site/rasters/dtm.tif', stale: false });
      expect(dtm.wgs84[0]).toBeGreaterThan(8.9);
      expect(dtm.wgs84[3]).toBeLessThan(48.8);

      // GeoTIFF download: an attachment, read back with its geo-referencing.
      const tifRes = await srv.get(dtm.geotiff);
      expect(tifRes.status).toBe(200);
      expect(tifRes.headers.get('content-disposition')).toBe('attachment; filename="site-dtm.tif"');
      expect(tifRes.headers.get('cache-control')).toMatch(/^private/);
      const tif = await readTif(Buffer.from(await tifRes.arrayBuffer()));
      expect([tif.width, tif.height]).toEqual([dtm.width, dtm.height]);
      expect(tif.origin.slice(0, 2)).toEqual([dtm.bounds[0], dtm.bounds[3]]);
      expect(tif.res.slice(0, 2)).toEqual([0.5, -0.5]);

      // An ortho XYZ tile: the pixel over a cell has that cell's colour, a tile beside the data is transparent.
      const utm = proj4('EPSG:32632', 'EPSG:4326');
      const orthoTif = await readTif(storedTif('site', 'ortho'));
      const z = 19, cx = (dtm.bounds[0] + dtm.bounds[2]) / 2, cy = (dtm.bounds[1] + dtm.bounds[3]) / 2;
      const [lon, lat] = utm.forward([cx, cy]);
      const n = 2 ** z, fx = ((lon + 180) / 360) * n, s = Math.sin((lat * Math.PI) / 180), fy = (0.5 - Math.log((1 + s) / (1 - s)) / (4 * Math.PI)) * n;
      const [tx, ty] = [Math.floor(fx), Math.floor(fy)];
      const tileUrl = by.ortho.tiles.replace('{z}', String(z)).replace('{x}', String(tx)).replace('{y}', String(ty));
      const t1 = await srv.get(tileUrl);
      expect(t1.status).toBe(200);
      expect(t1.headers.get('content-type')).toBe('image/png');
      expect(t1.headers.get('cache-control')).toBe('private, max-age=31536000, immutable');
      const etag = t1.headers.get('etag')!;
      const { data: px, info } = await sharp(Buffer.from(await t1.arrayBuffer())).raw().toBuffer({ resolveWithObject: true });
      expect([info.width, info.height, info.channels]).toEqual([256, 256, 4]);
      // Pixel (128, 128)'s centre back to the dataset's CRS, then its cell.
      const pfx = tx + (128 + 0.5) / 256, pfy = ty + (128 + 0.5) / 256;
      const plon = (pfx / n) * 360 - 180, plat = (Math.atan(Math.sinh(Math.PI * (1 - (2 * pfy) / n))) * 180) / Math.PI;
      const [ux, uy] = utm.inverse([plon, plat]);
      const ci = Math.floor((ux - dtm.bounds[0]) / 0.5), cj = Math.floor((dtm.bounds[3] - uy) / 0.5), k = (cj * orthoTif.width + ci) * 4;
      const want = [...orthoTif.data.subarray(k, k + 4)];
      expect(want[3]).toBe(255);
      expect([...px.subarray((128 * 256 + 128) * 4, (128 * 256 + 128) * 4 + 4)]).toEqual(want);
      expect((await srv.get(tileUrl, 'owner', { 'if-none-match': etag })).status).toBe(304);
      const beside = await srv.get(by.ortho.tiles.replace('{z}', String(z)).replace('{x}', String(tx + 40)).replace('{y}', String(ty)));
      const bpx = (await sharp(Buffer.from(await beside.arrayBuffer())).raw().toBuffer());
      expect(bpx.every((v, i) => (i & 3) !== 3 || v === 0)).toBe(true);
      // The DTM as shaded relief: opaque over the data.
      const relief = await sharp(Buffer.from(await (await srv.get(by.dtm.tiles.replace('{z}', String(z)).replace('{x}', String(tx)).replace('{y}', String(ty)))).arrayBuffer())).raw().toBuffer();
      expect(relief[(128 * 256 + 128) * 4 + 3]).toBe(255);
      // An old version and a tile outside its level: clear errors.
      const stale = await srv.get(tileUrl.replace(`/v/${by.ortho.version}/`, '/v/old-1/'));
      expect(stale.status).toBe(404);
      expect((await stale.json()).error).toMatchObject({ code: 'stale_version', current: by.ortho.version });
      expect((await srv.get(by.ortho.tiles.replace('{z}/{x}/{y}', '2/9/0'))).status).toBe(400);

      // Terrain: the geographic tile holding the centre, level 17 (~150 m): heights equal the DTM's.
      const L = 17, w = 180 / 2 ** L, gx = Math.floor((lon + 180) / w), gy = Math.floor((90 - lat) / w);
      const tr = await srv.get(dtm.terrain.replace('{z}', String(L)).replace('{x}', String(gx)).replace('{y}', String(gy)));
      expect(tr.status).toBe(200);
      const hb = Buffer.from(await tr.arrayBuffer());
      expect(hb.length).toBe(65 * 65 * 4);
      const dz = (await readTif(storedTif('site', 'dtm'))).data as Float32Array;
      let compared = 0;
      for (let j = 0; j < 65; j++) {
        for (let i = 0; i < 65; i++) {
          const slon = -180 + gx * w + (w * i) / 64, slat = 90 - gy * w - (w * j) / 64;
          const [sx, sy] = utm.inverse([slon, slat]);
          const fi = (sx - dtm.bounds[0]) / 0.5 - 0.5, fj = (dtm.bounds[3] - sy) / 0.5 - 0.5;
          if (fi < 1 || fj < 1 || fi > dtm.width - 2 || fj > dtm.height - 2) continue;
          const i0 = Math.floor(fi), j0 = Math.floor(fj), ti = fi - i0, tj = fj - j0;
          const c = [dz[j0 * dtm.width + i0]!, dz[j0 * dtm.width + i0 + 1]!, dz[(j0 + 1) * dtm.width + i0]!, dz[(j0 + 1) * dtm.width + i0 + 1]!];
          if (c.some((v) => v === -9999)) continue;
          const want = (c[0]! * (1 - ti) + c[1]! * ti) * (1 - tj) + (c[2]! * (1 - ti) + c[3]! * ti) * tj;
          expect(Math.abs(hb.readFloatLE((j * 65 + i) * 4) - want)).toBeLessThan(1e-3);
          compared++;
        }
      }
      expect(compared).toBeGreaterThan(500);
      const far = await srv.get(dtm.terrain.replace('{z}', '5').replace('{x}', '0').replace('{y}', '0'));
      expect(far.status).toBe(404);
      expect((await far.json()).error.code).toBe('no_data');
    } finally {
      await srv.close();
    }
  }, 180_000);
});
