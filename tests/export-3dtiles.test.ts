/**
 * `vantage export --format 3dtiles`: the shared scene (export-fixture.ts) as a 3D Tiles 1.1 tileset. Every
 * GLB passes Khronos' gltf-validator with no error, tileset.json passes the project's schema check, the
 * tiles hold every stored point once (refine ADD), and a tile decoded here (meshoptimizer's decoder, then
 * KHR_mesh_quantization's node scale and translation, then the root transform) gives back the stored
 * coordinates within half the tile's quantization step on each frame axis (the step read from the tile
 * itself, and stated in the tileset); colours, classification, intensity and the layer columns exactly.
 * The workspace tileset lists the datasets the caller may view, by links that resolve.
 */
import fs from 'node:fs';
import http from 'node:http';
import { createRequire } from 'node:module';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import zlib from 'node:zlib';
import proj4 from 'proj4';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { MeshoptDecoder } from 'meshoptimizer';
// @ts-expect-error: gltf-validator ships no types
import validator from 'gltf-validator';
import { Tiles3dExport, checkStructuralMetadata, checkTileset, geodeticToEcef, type TileJson, type TilesetJson } from '@vantage/export';
import { createServer, type RunningServer, type VantageServer } from '@vantage/server';
import { projDefinition, type Store } from '@vantage/store';
import { createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { describeScene, generateScene } from '@vantage/scene';
import { dropScene, meta, prepareScene, store, tmp, vantage, storeDir } from './export-fixture.ts';
import { sharedData } from './data.ts';

let vs: VantageServer, srv: RunningServer, token = '';
beforeAll(async () => {
  await MeshoptDecoder.ready;
  await prepareScene('vantage-export-3dtiles-');
  vs = createServer({ storeDir, webRoot: path.join(tmp, 'no-web'), pipelineDirs: [], pipelineThreads: 1 });
  srv = await vs.listen(0, '127.0.0.1');
  const u = await vs.access.users.create({ username: 'owner', password: 'owner password 42', role: 'user' });
  token = (await vs.access.users.createToken(u.id, 'test')).token;
  await vs.access.datasets.set('site', { owner: u.id, public: false });
}, 240_000);
afterAll(async () => {
  await srv?.close();
  dropScene();
});
/** A GET as the bytes sent (node:http: no automatic decompression). */
function rawGet(p: string, headers: Record<string, string>): Promise<{ status: number; headers: http.IncomingHttpHeaders; body: Buffer }> {
  return new Promise((resolve, reject) => {
    http.get(`${srv.url}${p}`, { headers }, (res) => {
      const parts: Buffer[] = [];
      res.on('data', (d: Buffer) => parts.push(d));
      res.on('end', () => resolve({ status: res.statusCode!, headers: res.headers, body: Buffer.concat(parts) }));
    }).on('error', reject);
  });
}
const get = (p: string, headers: Record<string, string> = {}) => fetch(`${srv.url}${p}`, { headers: { authorization: `Bearer ${token}`, ...headers } });

interface Glb { json: any; bin: Buffer }
function readGlb(b: Buffer): Glb {
  expect(b.readUInt32LE(0)).toBe(0x46546c67);
  expect(b.readUInt32LE(8)).toBe(b.length);
  const jl = b.readUInt32LE(12);
  const json = JSON.parse(b.subarray(20, 20 + jl).toString());
  const bl = b.readUInt32LE(20 + jl);
  return { json, bin: b.subarray(28 + jl, 28 + jl + bl) };
}
/**
 * A buffer view's bytes: KHR_meshopt_compression'd ones (vertex codec v1) decoded from the binary chunk,
 * others as they are. The extension's fallback rules: the view names a fallback buffer, which has no data
 * (no uri), so the extension must be required.
 */
function viewBytes(g: Glb, index: number): Uint8Array {
  const bv = g.json.bufferViews[index];
  expect(bv.extensions?.EXT_meshopt_compression).toBeUndefined();
  const m = bv.extensions?.KHR_meshopt_compression;
  if (!m) return new Uint8Array(g.bin.buffer, g.bin.byteOffset + (bv.byteOffset ?? 0), bv.byteLength);
  expect(m.buffer).toBe(0);
  expect(g.json.buffers[bv.buffer].extensions.KHR_meshopt_compression.fallback).toBe(true);
  expect(g.json.buffers[bv.buffer].uri).toBeUndefined();
  expect(g.json.extensionsRequired).toContain('KHR_meshopt_compression');
  // Version 1 of the vertex codec: its header byte 0xa1 (v0: 0xa0).
  expect(g.bin[m.byteOffset ?? 0]).toBe(0xa1);
  expect(m.count * m.byteStride).toBe(bv.byteLength);
  const out = new Uint8Array(m.count * m.byteStride);
  MeshoptDecoder.decodeGltfBuffer(out, m.count, m.byteStride, new Uint8Array(g.bin.buffer, g.bin.byteOffset + (m.byteOffset ?? 0), m.byteLength), m.mode, m.filter);
  return out;
}
/** An accessor's values as numbers (honouring byteStride). */
function accessor(g: Glb, semantic: string): { values: number[][]; acc: any } {
  const prim = g.json.meshes[0].primitives[0];
  const acc = g.json.accessors[prim.attributes[semantic]];
  const bv = g.json.bufferViews[acc.bufferView];
  const comps = { SCALAR: 1, VEC3: 3, VEC4: 4 }[acc.type as string]!;
  const size = { 5120: 1, 5121: 1, 5122: 2, 5123: 2, 5126: 4 }[acc.componentType as number]!;
  const stride = bv.byteStride ?? comps * size;
  const bytes = viewBytes(g, acc.bufferView);
  const dv = new DataView(bytes.buffer, bytes.byteOffset + (acc.byteOffset ?? 0));
  const rd = (o: number): number => ({ 5120: () => dv.getInt8(o), 5121: () => dv.getUint8(o), 5122: () => dv.getInt16(o, true), 5123: () => dv.getUint16(o, true), 5126: () => dv.getFloat32(o, true) } as Record<number, () => number>)[acc.componentType]!();
  const values: number[][] = [];
  for (let i = 0; i < acc.count; i++) values.push(Array.from({ length: comps }, (_, k) => rd(i * stride + k * size)));
  return { values, acc };
}
/**
 * A tile's positions in the frame (east, north, up): the 16-bit integers through the node's scale and
 * translation (KHR_mesh_quantization), glTF y-up (x, y, z) → frame (x, -z, y); and the step per frame axis.
 */
function framePositions(g: Glb): { enu: number[][]; step: number[] } {
  const acc = accessor(g, 'POSITION');
  expect(acc.acc.componentType).toBe(5123);
  expect(g.json.extensionsRequired).toEqual(expect.arrayContaining(['KHR_mesh_quantization', 'KHR_meshopt_compression']));
  const { translation: t, scale: s } = g.json.nodes[0] as { translation: number[]; scale: number[] };
  const enu = acc.values.map((q) => [t[0]! + s[0]! * q[0]!, -(t[2]! + s[2]! * q[2]!), t[1]! + s[1]! * q[1]!]);
  return { enu, step: [s[0]!, s[2]!, s[1]!] };
}
function tiles(t: TileJson, out: TileJson[] = []): TileJson[] {
  out.push(t);
  for (const c of t.children ?? []) tiles(c, out);
  return out;
}

interface DecodeStats { points: number; worst: number; maxErr: number; wrong: number; compared: number; bytes: number; wire: number; bin: number; raw: number; warnings: number }
/**
 * Every tile of a written tileset against the store: validator-clean, its points decoded (meshopt, then the
 * quantization) within half the tile's step of the stored ones on each frame axis (`worst`, in steps), the
 * step the tileset states the tile's own, RGB, classification, intensity and every layer column exactly
 * (`wrong` counts mismatches), the point feature IDs. Also the bytes: as files, brotli'd as the server
 * sends them (`wire`), the binary chunks and their uncompressed layout (`raw`).
 */
async function decodeCheck(st: Store, id: string, out: string, ts: TilesetJson, onTile?: (g: Glb, t: TileJson) => void): Promise<DecodeStats> {
  const dm = st.getDataset(id)!;
  const M = ts.root.transform!;
  const def = projDefinition(dm.crs)!;
  expect(def).toBeTruthy();
  const conv = proj4(def, 'EPSG:4326');
  const zm = (proj4.Proj(def) as unknown as { to_meter?: number }).to_meter ?? 1;
  const nodes = new Map(st.nodes(id).map((n) => [n.key, n]));
  const layers = st.listLayers(id);
  const r: DecodeStats = { points: 0, worst: 0, maxErr: 0, wrong: 0, compared: 0, bytes: 0, wire: 0, bin: 0, raw: 0, warnings: 0 };
  for (const t of tiles(ts.root).filter((x) => x.content)) {
    const key = /^tiles\/(r[0-7]*)\.glb$/.exec(t.content!.uri)![1]!;
    const buf = fs.readFileSync(path.join(out, t.content!.uri));
    r.bytes += buf.length;
    r.wire += zlib.brotliCompressSync(buf, { params: { [zlib.constants.BROTLI_PARAM_QUALITY]: 5 } }).length;
    const rep = await validator.validateBytes(new Uint8Array(buf));
    expect(rep.issues.numErrors, JSON.stringify(rep.issues.messages.slice(0, 5))).toBe(0);
    r.warnings += rep.issues.numWarnings;
    const g = readGlb(buf);
    r.bin += g.bin.length;
    r.raw += g.json.buffers[1].byteLength;
    expect(g.json.meshes[0].primitives[0].mode).toBe(0);
    const { enu, step } = framePositions(g);
    // The step the tileset states is the tile's own.
    for (let k = 0; k < 3; k++) expect(Math.abs(t.extras!.quantizationStep[k]! / step[k]! - 1)).toBeLessThan(1e-5);
    const node = nodes.get(key)!;
    expect(enu.length).toBe(node.numPoints);
    r.points += enu.length;
    // EXT_mesh_features: the implicit feature ID is the vertex index, the point's index in the stored node.
    expect(g.json.meshes[0].primitives[0].extensions.EXT_mesh_features.featureIds).toEqual([{ featureCount: node.numPoints, label: 'point' }]);
    const c = st.readNodePoints(id, node);
    // Pairs of (decoded, stored) columns compared exactly.
    const pairs: [ArrayLike<number>[] | number[][], ArrayLike<number>, number][] = [];
    const col = (sem: string) => accessor(g, sem).values;
    if (c.attributes.red) {
      const rgb = accessor(g, 'COLOR_0');
      const s = rgb.acc.extras.lasScale as number;
      expect([256, 257, 1]).toContain(s);
      for (const [k, n] of (['red', 'green', 'blue'] as const).entries()) pairs.push([rgb.values.map((v) => [v[k]! * s]), c.attributes[n] as Uint16Array, 0]);
    }
    pairs.push([col('_CLASSIFICATION'), c.attributes.classification as Uint8Array, 0]);
    pairs.push([col('_INTENSITY'), c.attributes.intensity as Uint16Array, 0]);
    for (const l of layers) {
      const cols = st.layerNode(id, l.name, key)!;
      for (const a of l.attributes) {
        const v = Array.from(cols.attributes[a.name] as ArrayLike<number>, (x) => (Number.isNaN(x) ? -3.4028234663852886e38 : Math.fround(Number(x))));
        // The property id is the metadata id of `<layer>_<attribute>`; its semantic `_` + upper case.
        pairs.push([col(`_${`${l.name}_${a.name}`.replace(/[^A-Za-z0-9_]/g, '_').toUpperCase()}`), v, 0]);
      }
    }
    for (let i = 0; i < enu.length; i++) {
      const x = c.X[i]! * dm.scale[0] + dm.offset[0], y = c.Y[i]! * dm.scale[1] + dm.offset[1], z = c.Z[i]! * dm.scale[2] + dm.offset[2];
      const [lon, lat] = conv.forward([x, y]);
      const want = geodeticToEcef(lon!, lat!, z * zm);
      // The stored point in the frame: ECEF minus the root's origin, on the root's (orthonormal) axes.
      const d = [0, 1, 2].map((k) => want[k]! - M[12 + k]!);
      const f = [0, 1, 2].map((a) => M[a * 4]! * d[0]! + M[a * 4 + 1]! * d[1]! + M[a * 4 + 2]! * d[2]!);
      for (let k = 0; k < 3; k++) r.worst = Math.max(r.worst, Math.abs(enu[i]![k]! - f[k]!) / step[k]!);
      r.maxErr = Math.max(r.maxErr, Math.hypot(enu[i]![0]! - f[0]!, enu[i]![1]! - f[1]!, enu[i]![2]! - f[2]!));
      for (const [dec, stored] of pairs) {
        r.compared++;
        if ((dec[i] as number[])[0] !== Number(stored[i])) r.wrong++;
      }
    }
    onTile?.(g, t);
  }
  return r;
}

describe('vantage export --format 3dtiles', () => {
  it('writes a valid tileset whose tiles give back the stored points', async () => {
    const out = path.join(tmp, '3dtiles');
    const r = vantage('export', 'site', '--store', storeDir, '--format', '3dtiles', '--out', out, '--json');
    expect(r.stderr, r.stderr).toBe('');
    expect(r.code).toBe(0);
    const rep = JSON.parse(r.stdout);
    const ts = JSON.parse(fs.readFileSync(path.join(out, 'tileset.json'), 'utf8')) as TilesetJson;
    expect(checkTileset(ts)).toEqual([]);
    expect(ts.asset.version).toBe('1.1');
    expect(ts.root.refine).toBe('ADD');
    // The schema check itself refuses what the spec refuses.
    expect(checkTileset({ ...ts, root: { ...ts.root, boundingVolume: { box: [1, 2] } } }).join()).toMatch(/root\.boundingVolume\.box/);
    expect(checkTileset({ ...ts, geometricError: -1 }).join()).toMatch(/geometricError/);
    expect(checkTileset({ asset: { version: '1.1' }, geometricError: 1, root: { ...ts.root, transform: [1] } }).join()).toMatch(/root\.transform/);

    const all = tiles(ts.root).filter((t) => t.content);
    const r3 = await decodeCheck(store, 'site', out, ts, (g, t) => {
      // The metadata schema describes each custom attribute.
      expect(checkStructuralMetadata(g.json)).toEqual([]);
      if (t === all[0]) {
        // The check refuses what the extension refuses: a property attribute without its class property, a
        // 32-bit integer property attribute, a semantic the primitive lacks.
        const bad = structuredClone(g.json);
        delete bad.extensions.EXT_structural_metadata.schema.classes.point.properties.intensity;
        bad.extensions.EXT_structural_metadata.schema.classes.point.properties.classification.componentType = 'UINT32';
        delete bad.meshes[0].primitives[0].attributes._MARKS_RANK;
        expect(checkStructuralMetadata(bad)).toEqual([
          'schema.classes.point.properties.classification: componentType UINT32 cannot be a property attribute',
          'propertyAttributes.0.properties.intensity: not a property of class point',
          'propertyAttributes.0.properties.marks_rank: no primitive attribute _MARKS_RANK',
        ]);
      }
      const sm = g.json.extensions.EXT_structural_metadata;
      expect(sm.schema.classes.point.properties.classification).toMatchObject({ type: 'SCALAR', componentType: 'UINT8' });
      expect(sm.propertyAttributes[0].properties.marks_half).toEqual({ attribute: '_MARKS_HALF' });
    });
    const { points, worst, maxErr, wrong, bytes, warnings } = r3;
    // Every attribute compared: red, green, blue, class, intensity, the layer's two columns.
    expect(r3.compared).toBe(7 * meta.pointCount);
    expect(points).toBe(meta.pointCount);
    expect(rep.points).toBe(meta.pointCount);
    expect(wrong).toBe(0);
    // Within half a step (rounding), plus the float64 arithmetic of the frame (1e-9 m on 1e-4 m steps).
    expect(worst).toBeLessThan(0.5 + 1e-4);
    expect(worst).toBeGreaterThan(0.3); // the bound is the real one: quantization does round
    // meshopt does its work: the binary chunks are well under their uncompressed layout (16-bit positions in
    // 8-byte slots, scalars in 4-byte ones; 28 B/pt here), itself under the float32 layout tiles had before.
    expect(r3.bin / r3.raw).toBeLessThan(0.45);
    console.log(`3dtiles: ${all.length} tiles, ${points} points, ${(bytes / points).toFixed(2)} B/pt (brotli'd as served ${(r3.wire / points).toFixed(2)}; ` +
      `binary ${(r3.bin / points).toFixed(2)} of ${(r3.raw / points).toFixed(2)} uncompressed), ${rep.msPerTile.toFixed(1)} ms/tile, ` +
      `${Math.round(rep.pointsPerSecond)} pts/s, validator warnings ${warnings}, max error ${(maxErr * 1000).toFixed(3)} mm, worst ${worst.toFixed(4)} step`);
  }, 180_000);

  // A real file with RGB, stored in centimetres (so the step is the stored 1 cm where extent / 65535 is finer).
  const REAL = sharedData('pdal/las_with_several_extra_byte_bloc.laz');
  it.skipIf(!fs.existsSync(REAL))('a real file (las_with_several_extra_byte_bloc.laz, 698 k points): validator-clean tiles that decode back, at most 6.9 B/pt', async () => {
    await ingest(storeDir, [REAL], { id: 'real', workers: 1 });
    const out = path.join(tmp, 'real-3dtiles');
    const r = vantage('export', 'real', '--store', storeDir, '--format', '3dtiles', '--out', out, '--json');
    expect(r.stderr, r.stderr).toBe('');
    expect(r.code).toBe(0);
    const rep = JSON.parse(r.stdout);
    const ts = JSON.parse(fs.readFileSync(path.join(out, 'tileset.json'), 'utf8')) as TilesetJson;
    expect(checkTileset(ts)).toEqual([]);
    const d = await decodeCheck(store, 'real', out, ts);
    expect(d.points).toBe(697_721);
    expect(d.compared).toBe(5 * d.points); // red, green, blue, class, intensity
    expect(d.wrong).toBe(0);
    expect(d.worst).toBeLessThan(0.5 + 1e-4);
    // Every attribute, as files (the issue's bound) and brotli'd as the tile route sends it; see docs/api.md.
    expect(d.bytes / d.points).toBeLessThanOrEqual(6.9);
    expect(d.wire / d.points).toBeLessThanOrEqual(6.9);
    console.log(`3dtiles (${path.basename(REAL)}): ${rep.tiles} tiles, ${(d.bytes / d.points).toFixed(2)} B/pt as files, ${(d.wire / d.points).toFixed(2)} as served, ` +
      `${rep.msPerTile.toFixed(1)} ms/tile, max error ${(d.maxErr * 1000).toFixed(2)} mm, worst ${d.worst.toFixed(4)} step`);
  }, 180_000);

  it('CesiumJS 1.145\'s own glTF loader reads the tiles: KHR_meshopt_compression views, 16-bit positions, feature IDs, property attributes, the same values', async () => {
    const out = path.join(tmp, '3dtiles');
    if (!fs.existsSync(path.join(out, 'tileset.json'))) expect(vantage('export', 'site', '--store', storeDir, '--format', '3dtiles', '--out', out).code).toBe(0);
    // Cesium probes WebP support through an Image while it loads a glTF; Node has none (no textures here).
    (globalThis as any).Image ??= class { set src(_: string) { setTimeout(() => (this as any).onerror?.(new Error('no images in Node'))); } };
    // The engine the web app's `cesium` (1.145) runs on.
    expect(createRequire(import.meta.url)('cesium/package.json').version).toMatch(/^1\.145\./);
    const C = await import('@cesium/engine') as any;
    // Cesium's meshopt decoder (its own copy of meshoptimizer) starts asynchronously, as in a browser.
    const engineRequire = createRequire(createRequire(import.meta.url).resolve('@cesium/engine'));
    await (await import(pathToFileURL(engineRequire.resolve('meshoptimizer')).href)).MeshoptDecoder.ready;
    const ts = JSON.parse(fs.readFileSync(path.join(out, 'tileset.json'), 'utf8')) as TilesetJson;
    const uris = tiles(ts.root).filter((t) => t.content).map((t) => t.content!.uri);
    for (const uri of [uris[0]!, uris[uris.length - 1]!]) {
      const buf = fs.readFileSync(path.join(out, uri));
      const loader = new C.GltfLoader({
        typedArray: new Uint8Array(buf), gltfResource: new C.Resource({ url: `http://localhost/${uri}` }), baseResource: new C.Resource({ url: 'http://localhost/' }),
        loadAttributesAsTypedArray: true, asynchronous: false,
      });
      await loader.load();
      const frameState = { context: { webgl2: true }, mode: C.SceneMode.SCENE3D, afterRender: [] };
      let ready = false;
      for (let i = 0; i < 500 && !ready; i++) {
        ready = loader.process(frameState);
        if (!ready) await new Promise((r) => setTimeout(r, 5));
      }
      expect(ready, uri).toBe(true);
      const prim = loader.components.nodes[0].primitives[0];
      const byName = new Map<string, any>(prim.attributes.map((a: any) => [a.name, a]));
      const g = readGlb(buf);
      const mine = accessor(g, 'POSITION').values;
      expect(Array.from(byName.get('POSITION').typedArray as Uint16Array)).toEqual(mine.flat());
      expect(Array.from(byName.get('_CLASSIFICATION').typedArray as Uint8Array)).toEqual(accessor(g, '_CLASSIFICATION').values.flat());
      expect(Array.from(byName.get('_MARKS_RANK').typedArray as Uint16Array)).toEqual(accessor(g, '_MARKS_RANK').values.flat());
      const sc = loader.components.nodes[0].scale;
      expect([sc.x, sc.y, sc.z]).toEqual(g.json.nodes[0].scale);
      expect(prim.featureIds.map((f: any) => [f.constructor.name, f.featureCount, f.label, f.offset, f.repeat])).toEqual([['FeatureIdImplicitRange', mine.length, 'point', 0, 1]]);
      expect(Object.keys(loader.components.structuralMetadata.propertyAttributes[0].properties)).toEqual(['classification', 'intensity', 'marks_rank', 'marks_half']);
      loader.destroy();
    }
  }, 60_000);

  it('tiles made in worker threads are the same bytes as on one thread; a worker that cannot open the files fails the export, naming the dataset', async () => {
    const ex = await Tiles3dExport.open(store, 'site');
    try {
      const one = path.join(tmp, '3dtiles-one'), three = path.join(tmp, '3dtiles-three');
      const a = await ex.writeDir(one, undefined, { workers: 1 });
      const b = await ex.writeDir(three, undefined, { workers: 3 });
      expect(b).toMatchObject({ tiles: a.tiles, points: meta.pointCount, bytes: a.bytes });
      const names = fs.readdirSync(path.join(one, 'tiles')).sort();
      expect(names.length).toBe(a.tiles);
      expect(fs.readdirSync(path.join(three, 'tiles')).sort()).toEqual(names);
      for (const f of ['tileset.json', ...names.map((n) => `tiles/${n}`)]) expect(fs.readFileSync(path.join(three, f)).equals(fs.readFileSync(path.join(one, f))), f).toBe(true);
      // Workers open the files by name; the calling thread reads through the descriptors it opened first. With
      // the nodes file gone (a re-ingest removed the version), one thread still exports, workers cannot.
      const file = ex.files.nodesFile;
      fs.renameSync(file, `${file}.away`);
      try {
        await expect(ex.writeDir(path.join(tmp, '3dtiles-gone'), undefined, { workers: 2 })).rejects.toThrow('dataset "site" was re-ingested or its layers replaced during the export; try again');
        expect((await ex.writeDir(path.join(tmp, '3dtiles-gone-1'), undefined, { workers: 1 })).bytes).toBe(a.bytes);
      } finally {
        fs.renameSync(`${file}.away`, file);
      }
    } finally {
      await ex.close();
    }
  }, 120_000);

  it('the HTTP routes answer the CLI\'s tileset and GLB bytes, with ETag / 304, under the dataset\'s rights', async () => {
    const out = path.join(tmp, '3dtiles');
    if (!fs.existsSync(path.join(out, 'tileset.json'))) expect(vantage('export', 'site', '--store', storeDir, '--format', '3dtiles', '--out', out).code).toBe(0);
    const r = await get('/api/datasets/site/3dtiles/tileset.json');
    expect(r.status).toBe(200);
    expect(r.headers.get('cache-control')).toMatch(/^private, no-cache/);
    const etag = r.headers.get('etag')!;
    const ts = await r.json() as TilesetJson;
    expect(checkTileset(ts)).toEqual([]);
    const uris = tiles(ts.root).filter((t) => t.content).map((t) => t.content!.uri);
    const m = /^\.\.\/v\/([a-z0-9-]+)\/3dtiles\/tiles\/r[0-7]*\.glb$/.exec(uris[0]!)!;
    expect(m).toBeTruthy();
    const ver = m[1]!;
    // The same tree as the CLI's, the URIs apart.
    const file = fs.readFileSync(path.join(out, 'tileset.json'), 'utf8');
    expect(JSON.stringify(ts).replaceAll(`../v/${ver}/3dtiles/`, '')).toBe(file);
    expect((await get('/api/datasets/site/3dtiles/tileset.json', { 'if-none-match': etag })).status).toBe(304);
    for (const u of uris) {
      const url = new URL(u, `${srv.url}/api/datasets/site/3dtiles/tileset.json`).pathname;
      const g = await get(url);
      expect(g.status, url).toBe(200);
      expect(g.headers.get('content-type')).toBe('model/gltf-binary');
      expect(g.headers.get('cache-control')).toBe('private, max-age=31536000, immutable');
      const key = /(r[0-7]*)\.glb$/.exec(u)![1]!;
      expect(Buffer.from(await g.arrayBuffer()).equals(fs.readFileSync(path.join(out, 'tiles', `${key}.glb`))), key).toBe(true);
      expect((await get(url, { 'if-none-match': g.headers.get('etag')! })).status).toBe(304);
    }
    // Rights: the private dataset does not exist for anonymous callers.
    const anon = (p: string) => fetch(`${srv.url}${p}`);
    expect((await anon('/api/datasets/site/3dtiles/tileset.json')).status).toBe(404);
    const first = new URL(uris[0]!, `${srv.url}/api/datasets/site/3dtiles/tileset.json`).pathname;
    const a = await anon(first);
    expect(a.status).toBe(404);
    expect(await a.json()).toEqual({ error: { code: 'dataset_not_found', message: 'no dataset "site"' } });
    // A stale version and a key the tree does not have: clear 404s.
    const stale = await get(first.replace(`/v/${ver}/`, '/v/old-version/'));
    expect(stale.status).toBe(404);
    expect((await stale.json()).error).toMatchObject({ code: 'stale_version', current: ver });
    expect((await get(`/api/datasets/site/v/${ver}/3dtiles/tiles/r77777777.glb`)).status).toBe(404);
  }, 120_000);

  it('a dataset without CRS: a local frame, said in the tileset and on stderr, that gives back its coordinates', async () => {
    const opts = { points: 5_000, seed: 5 };
    const sc = describeScene(opts);
    const las = path.join(tmp, 'plain.las');
    const w = await createPointWriter(las, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset });
    for (const c of generateScene(opts)) await w.writeChunk(c);
    await w.close();
    await ingest(storeDir, [las], { id: 'plain', workers: 1 });
    const out = path.join(tmp, 'plain-3dtiles');
    const r = vantage('export', 'plain', '--store', storeDir, '--format', '3dtiles', '--out', out);
    expect(r.code, r.stderr).toBe(0);
    expect(r.stderr).toMatch(/warning: dataset "plain" has no usable CRS: tiles are in its own coordinates/);
    const ts = JSON.parse(fs.readFileSync(path.join(out, 'tileset.json'), 'utf8')) as TilesetJson;
    expect(checkTileset(ts)).toEqual([]);
    expect(ts.asset.extras).toMatchObject({ frame: 'local', note: expect.stringMatching(/no usable CRS/) });
    // A one-node dataset: its root is a leaf (error 0), but the tileset's own error is the box's size, else
    // CesiumJS never draws it (its traversal stops when the tileset's error is under the SSE limit).
    expect(ts.root.children ?? []).toEqual([]);
    expect(ts.root.geometricError).toBe(0);
    const h = ts.root.boundingVolume.box.slice(3);
    expect(ts.geometricError).toBeCloseTo(2 * Math.hypot(...h), 6);
    const M = ts.root.transform!;
    expect(M.slice(0, 12)).toEqual([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0]);
    const pm = store.getDataset('plain')!;
    let points = 0, worst = 0;
    for (const t of tiles(ts.root).filter((x) => x.content)) {
      const buf = fs.readFileSync(path.join(out, t.content!.uri));
      expect((await validator.validateBytes(new Uint8Array(buf))).issues.numErrors).toBe(0);
      const g = readGlb(buf);
      const { enu, step } = framePositions(g);
      const c = store.readNodePoints('plain', store.node('plain', /(r[0-7]*)\.glb$/.exec(t.content!.uri)![1]!)!);
      points += enu.length;
      for (let i = 0; i < enu.length; i++) {
        const want = [c.X[i]! * pm.scale[0] + pm.offset[0], c.Y[i]! * pm.scale[1] + pm.offset[1], c.Z[i]! * pm.scale[2] + pm.offset[2]];
        for (let k = 0; k < 3; k++) worst = Math.max(worst, Math.abs(enu[i]![k]! + M[12 + k]! - want[k]!) / step[k]!);
      }
    }
    expect(points).toBe(pm.pointCount);
    expect(worst).toBeLessThan(0.5 + 1e-4);
  }, 120_000);

  it('a workspace tileset: the datasets the caller may view, as external tilesets by relative links that resolve', async () => {
    // 'site' is private to its owner; 'plain' (ingested by the test above) is public.
    await vs.access.datasets.set('plain', { public: true });
    const owner = { authorization: `Bearer ${token}`, 'content-type': 'application/json' };
    const ws = await (await fetch(`${srv.url}/api/workspaces`, { method: 'POST', headers: owner, body: JSON.stringify({ name: 'globe', datasets: ['site', 'plain'] }) })).json() as { id: string };
    const other = await vs.access.users.create({ username: 'member', password: 'member password 42', role: 'user' });
    const otherToken = (await vs.access.users.createToken(other.id, 'test')).token;
    expect((await fetch(`${srv.url}/api/workspaces/${ws.id}/members/${other.id}`, { method: 'PUT', headers: owner, body: JSON.stringify({ level: 'view' }) })).status).toBe(200);
    const wsUrl = `${srv.url}/api/workspaces/${ws.id}/3dtiles/tileset.json`;
    const read = async (auth: Record<string, string>) => {
      const r = await fetch(wsUrl, { headers: auth });
      return { status: r.status, etag: r.headers.get('etag'), cache: r.headers.get('cache-control'), body: await r.json() as any };
    };
    const mine = await read({ authorization: `Bearer ${token}` });
    expect(mine.status).toBe(200);
    expect(mine.cache).toBe('private, no-cache');
    expect(checkTileset(mine.body)).toEqual([]);
    expect(mine.body.asset.extras).toMatchObject({ workspace: ws.id, frame: 'mixed', datasets: [{ id: 'plain', frame: 'local' }, { id: 'site', frame: 'enu' }] });
    const kids = mine.body.root.children as { boundingVolume: { box: number[] }; geometricError: number; content: { uri: string } }[];
    // In the workspace's order (dataset ids).
    expect(kids.map((k) => k.content.uri)).toEqual(['../../../datasets/plain/3dtiles/tileset.json', '../../../datasets/site/3dtiles/tileset.json']);
    for (const k of kids) {
      // The link resolves to the dataset's tileset (whose own links resolve, as the test above checks).
      const url = new URL(k.content.uri, wsUrl).href;
      const ts = await (await fetch(url, { headers: { authorization: `Bearer ${token}` } })).json() as TilesetJson;
      expect(k.geometricError).toBe(ts.geometricError);
      // The child's box is the dataset root's box in ECEF: its centre is the root box centre through the transform.
      const M = ts.root.transform!, b = ts.root.boundingVolume.box;
      const c = [0, 1, 2].map((r) => M[r]! * b[0]! + M[4 + r]! * b[1]! + M[8 + r]! * b[2]! + M[12 + r]!);
      expect(Math.hypot(...c.map((v, r) => v - k.boundingVolume.box[r]!))).toBeLessThan(1e-6);
      // The root's sphere holds the child's box corners.
      const [sx, sy, sz, rad] = mine.body.root.boundingVolume.sphere as number[];
      const kb = k.boundingVolume.box;
      for (const sg of [[1, 1, 1], [-1, 1, 1], [1, -1, 1], [1, 1, -1], [-1, -1, -1]]) {
        const corner = [0, 1, 2].map((r) => kb[r]! + sg[0]! * kb[3 + r]! + sg[1]! * kb[6 + r]! + sg[2]! * kb[9 + r]!);
        expect(Math.hypot(corner[0]! - sx!, corner[1]! - sy!, corner[2]! - sz!)).toBeLessThanOrEqual(rad!);
      }
    }
    expect((await fetch(wsUrl, { headers: { authorization: `Bearer ${token}`, 'if-none-match': mine.etag! } })).status).toBe(304);
    // A member who may not view the private dataset gets the workspace without it (and another ETag).
    const theirs = await read({ authorization: `Bearer ${otherToken}` });
    expect(theirs.status).toBe(200);
    expect(theirs.body.root.children.map((k: { content: { uri: string } }) => k.content.uri)).toEqual(['../../../datasets/plain/3dtiles/tileset.json']);
    expect(JSON.stringify(theirs.body)).not.toMatch(/site/);
    expect(theirs.etag).not.toBe(mine.etag);
    // Not a member: the workspace does not exist for them; an unknown id, and a malformed one: clear answers.
    const anon = await fetch(wsUrl);
    expect(anon.status).toBe(404);
    expect((await anon.json()).error.code).toBe('not_found');
    expect((await fetch(`${srv.url}/api/workspaces/wnosuchthing/3dtiles/tileset.json`, { headers: { authorization: `Bearer ${token}` } })).status).toBe(404);
    const bad = await fetch(`${srv.url}/api/workspaces/NOT..AN..ID/3dtiles/tileset.json`, { headers: { authorization: `Bearer ${token}` } });
    expect(bad.status).toBe(400);
    // The tiles the links lead to are served compressed to a client that takes it, and identical decoded.
    const siteTs = await (await fetch(new URL(kids[1]!.content.uri, wsUrl), { headers: { authorization: `Bearer ${token}` } })).json() as TilesetJson;
    const glbUrl = new URL(siteTs.root.content!.uri, new URL(kids[1]!.content.uri, wsUrl)).pathname;
    const raw = await rawGet(glbUrl, { authorization: `Bearer ${token}`, 'accept-encoding': 'br' });
    expect(raw.headers['content-encoding']).toBe('br');
    const plainGlb = await rawGet(glbUrl, { authorization: `Bearer ${token}` });
    expect(plainGlb.headers['content-encoding']).toBeUndefined();
    expect(zlib.brotliDecompressSync(raw.body).equals(plainGlb.body)).toBe(true);
    expect(raw.body.length).toBeLessThan(plainGlb.body.length);
    const gz = await rawGet(glbUrl, { authorization: `Bearer ${token}`, 'accept-encoding': 'gzip' });
    expect(gz.headers['content-encoding']).toBe('gzip');
    expect(zlib.gunzipSync(gz.body).equals(plainGlb.body)).toBe(true);
  }, 120_000);

  it('bad input: one clear line, exit 1, nothing written', () => {
    const bad = (args: string[], re: RegExp, out: string) => {
      const r = vantage('export', ...args, '--format', '3dtiles', '--out', out);
      expect(r.code, r.stderr).toBe(1);
      expect(r.stderr).toMatch(re);
      expect(r.stderr.trim().split('\n')).toHaveLength(1);
      expect(r.stderr).not.toMatch(/\n\s+at |node_modules/);
    };
    const out = path.join(tmp, 'bad-3dtiles');
    bad(['site', '--store', storeDir, '--bbox', '0,0,0,1,1,1'], /--format 3dtiles: --bbox and --classes are not supported/, out);
    bad(['nope', '--store', storeDir], /no dataset "nope"/, out);
    bad(['site', '--store', storeDir], /--out: cannot write .*does not exist/, path.join(tmp, 'no-such-folder', 'x'));
    const file = path.join(tmp, 'a-file');
    fs.writeFileSync(file, 'x');
    bad(['site', '--store', storeDir], /--out: .*a-file is a file; --format 3dtiles writes a folder/, file);
    expect(fs.existsSync(out)).toBe(false);
  }, 60_000);
});
