/**
 * A small generated store for the engine's tests: points on a few boxes' surfaces and a ground plane around
 * a known viewpoint, every style's field set from the index, ingested with small leaves so that the tree
 * has several levels.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { createPointWriter, standardDimensions } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { Store, type DatasetMeta } from '@vantage/store';
import { crsDefinition, placeDataset } from '@vantage/store/placement';
import type { PanoramaDataset } from '../src/index.ts';

export const ORIGIN: [number, number, number] = [500_000, 5_400_000, 100];

/** Deterministic pseudo-random in [0, 1). */
function rng(seed: number): () => number {
  let s = seed >>> 0;
  return () => { s = (s * 1664525 + 1013904223) >>> 0; return s / 2 ** 32; };
}

/**
 * Writes a LAS (format 3: rgb, intensity, classes, returns) of `n` points: a 60 m ground square at z = ORIGIN.z
 * around ORIGIN + `shift`, and walls of 4 boxes. Point i's fields are functions of i.
 */
/** Exact UTM 32N → `epsg` (proj4, through the placement module's exact map). */
function fromUtm32(epsg: number): (x: number, y: number) => [number, number] {
  if (epsg === 32632) return (x, y) => [x, y];
  const box = (d: number) => ORIGIN.map((v) => v + d) as [number, number, number];
  const p = placeDataset({ crs: { epsg: 32632 }, origin: ORIGIN, min: box(-200), max: box(200) }, { def: crsDefinition({ epsg }), origin: [0, 0, 0] });
  if (!p.reprojected) throw new Error(`cannot write the scene in EPSG:${epsg}: ${p.note}`);
  return (x, y) => { const r = p.toFrame([x, y, 0]); return [r[0], r[1]]; };
}

/** `epsg`: the CRS the file is written in (the same scene, its coordinates reprojected from UTM 32N). */
export async function writeScene(file: string, n: number, seed: number, shift: [number, number] = [0, 0], epsg = 32632): Promise<void> {
  const to = fromUtm32(epsg);
  const o = to(ORIGIN[0], ORIGIN[1]).map((v) => Math.round(v / 1000) * 1000);
  const w = await createPointWriter(file, { pointFormat: 3, version: '1.4', scale: [0.001, 0.001, 0.001], offset: [o[0], o[1], 0], crs: { epsg, source: 'geotiff' } });
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  const attributes: Record<string, any> = {};
  for (const d of standardDimensions(3)) {
    attributes[d.name] = new ({ u8: Uint8Array, i8: Int8Array, u16: Uint16Array, i16: Int16Array, u32: Uint32Array, i32: Int32Array, f32: Float32Array, f64: Float64Array } as any)[d.type](n);
  }
  const r = rng(seed);
  for (let i = 0; i < n; i++) {
    let x: number, y: number, z: number;
    if (i % 3 === 0) { // a wall of one of 4 boxes (10 m high) around the viewpoint
      const b = i % 4, a = r() * 20 - 10, h = r() * 10;
      const d = 15 + 5 * b;
      [x, y] = b === 0 ? [d, a] : b === 1 ? [a, d] : b === 2 ? [-d, a] : [a, -d];
      z = h;
    } else { x = r() * 60 - 30; y = r() * 60 - 30; z = 0; }
    const [rx, ry] = to(ORIGIN[0] + x + shift[0], ORIGIN[1] + y + shift[1]);
    X[i] = Math.round((rx - o[0]) * 1000); Y[i] = Math.round((ry - o[1]) * 1000); Z[i] = Math.round((ORIGIN[2] + z) * 1000);
    attributes.intensity[i] = (i * 37) % 65536;
    attributes.classification[i] = i % 3 === 0 ? 6 : i % 7 === 0 ? 3 : 2;
    attributes.returnNumber[i] = 1 + (i % 3); attributes.numberOfReturns[i] = 1 + ((i >> 1) % 3);
    if (attributes.returnNumber[i] > attributes.numberOfReturns[i]) attributes.returnNumber[i] = attributes.numberOfReturns[i];
    attributes.red[i] = (i * 7) % 65536; attributes.green[i] = (i * 13) % 65536; attributes.blue[i] = (i * 29) % 65536;
    attributes.gpsTime[i] = 1e6 + i / 10;
  }
  await w.writeChunk({ count: n, X, Y, Z, attributes });
  await w.close();
}

export interface Fixture { dir: string; store: Store; datasets: PanoramaDataset[]; cleanup(): void }

/** A store with one dataset per entry of `shifts` (ids a, b, …), `n` points each, in the CRSs `epsg` (default UTM 32N). */
export async function makeStore(n: number, shifts: [number, number][] = [[0, 0]], epsg: number[] = []): Promise<Fixture> {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-panorama-'));
  const ids: string[] = [];
  for (const [k, s] of shifts.entries()) {
    const id = String.fromCharCode(97 + k);
    const file = path.join(dir, `${id}.las`);
    await writeScene(file, n, 7 + k, s, epsg[k] ?? 32632);
    await ingest(path.join(dir, 'store'), [file], { id, workers: 1, maxLeafPoints: 2000 });
    ids.push(id);
  }
  const store = Store.open(path.join(dir, 'store'));
  const datasets = ids.map((id) => ({ meta: store.getDataset(id) as DatasetMeta, layers: store.listLayers(id) }));
  return { dir, store, datasets, cleanup: () => { store.close(); fs.rmSync(dir, { recursive: true, force: true }); } };
}
