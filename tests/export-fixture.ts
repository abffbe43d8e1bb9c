/**
 * The scene the `vantage export` tests share (export-copc.test.ts, export-cli.test.ts): a generated scene with
 * a layer, ingested (layers written by hand: `writeLayer`, also export.test.ts's); the CLI run as a process; the store's points and a file's points as comparable rows.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { expect } from 'vitest';
import { openPointFile, standardDimensions, type LasHeader } from '@vantage/las';
import type { PointChunk } from '@vantage/las/types';
import { ingest } from '@vantage/lod';
import { Store, encodeLayerNode, type DatasetMeta, type LayerNodeRecord } from '@vantage/store';
import { REPO_ROOT } from './data.ts';
import { writeSceneLas } from './scene-file.ts';

const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
/** The scene's folder, store and dataset (set by prepareScene). */
export let tmp = '', storeDir = '', store: Store, meta: DatasetMeta;

export function vantage(...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, maxBuffer: 1 << 26, timeout: 120_000, killSignal: 'SIGKILL' });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

/** The export as the CLI reports it (--json), failing on any warning or error. */
export function exportJson(...args: string[]): { points: number; bytes: number; out: string } {
  const r = vantage('export', 'site', '--store', storeDir, ...args, '--json');
  expect(r.stderr, r.stderr).toBe('');
  expect(r.code).toBe(0);
  return JSON.parse(r.stdout);
}

/** A Python with laspy (tests/python.ts), re-exported for the COPC tests. */
export { laspyPython } from './python.ts';

/** A layer written by hand into `store` (the export tests' layers): the given columns for the nodes down to `maxLevel` (deeper nodes: no values). */
export async function writeLayer(store: Store, ds: string, name: string, attrs: { name: string; type: 'u16' | 'f32' | 'i32'; value: (i: number, key: string) => number }[], maxLevel: number): Promise<void> {
  const m = store.getDataset(ds)!;
  const { version, workDir } = store.beginLayer(name);
  const fd = fs.openSync(path.join(workDir, 'layer.bin'), 'w');
  const recs: LayerNodeRecord[] = [];
  let at = 0, points = 0;
  for (const n of store.nodes(ds, { maxLevel }).filter((x) => x.numPoints > 0)) {
    const cols = Object.fromEntries(attrs.map((a) => {
      const arr = a.type === 'u16' ? new Uint16Array(n.numPoints) : a.type === 'i32' ? new Int32Array(n.numPoints) : new Float32Array(n.numPoints);
      for (let i = 0; i < n.numPoints; i++) arr[i] = a.value(i, n.key);
      return [a.name, arr];
    }));
    const br = zlib.brotliCompressSync(encodeLayerNode(n.numPoints, cols));
    fs.writeSync(fd, br, 0, br.length, at);
    recs.push({ key: n.key, numPoints: n.numPoints, byteOffset: at, byteSize: br.length });
    at += br.length; points += n.numPoints;
  }
  fs.closeSync(fd);
  await store.publishLayer(workDir, {
    datasetId: ds, name, version, datasetDir: m.dir,
    attributes: attrs.map((a) => ({ name: a.name, type: a.type, noData: a.type === 'u16' ? 65535 : a.type === 'i32' ? -0x80000000 : 'NaN', min: 0, max: 1e6 })),
    pointCount: points, nodeCount: recs.length, bytes: at, selection: { maxLevel }, runId: null, createdAt: new Date().toISOString(),
  }, recs);
}

/** A node's layer columns as the store holds them (no-data where the layer does not cover the node). */
function layerColumns(ds: string, key: string): ArrayLike<number>[] {
  const out: ArrayLike<number>[] = [];
  for (const l of store.listLayers(ds)) {
    const cols = store.layerNode(ds, l.name, key)!;
    for (const a of l.attributes) out.push(cols.attributes[a.name] as ArrayLike<number>);
  }
  return out;
}

export interface Box { bbox?: number[]; classes?: number[] }

/** The store's points (standard attributes of the dataset's format, its other attributes, the layers' columns) as sorted rows. */
export function storeRows(f: Box = {}): string[] {
  const m = meta;
  const std = standardDimensions(m.pointFormat).map((d) => d.name);
  const extra = m.dimensions.filter((d) => !std.includes(d.name)).map((d) => d.name);
  const out: string[] = [];
  for (const node of store.nodes('site')) {
    if (!node.numPoints) continue;
    const c = store.readNodePoints('site', node);
    const cols = [...[...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>), ...layerColumns('site', node.key)];
    for (let i = 0; i < c.count; i++) {
      const x = c.X[i]! * m.scale[0] + m.offset[0], y = c.Y[i]! * m.scale[1] + m.offset[1], z = c.Z[i]! * m.scale[2] + m.offset[2];
      const b = f.bbox;
      if (b && (x < b[0]! || y < b[1]! || z < b[2]! || x > b[3]! || y > b[4]! || z > b[5]!)) continue;
      if (f.classes && !f.classes.includes((c.attributes.classification as Uint8Array)[i]!)) continue;
      out.push(row(c, cols, i));
    }
  }
  return out.sort();
}

export function row(c: Pick<PointChunk, 'X' | 'Y' | 'Z'>, cols: ArrayLike<number | bigint | null>[], i: number): string {
  let s = `${c.X[i]} ${c.Y[i]} ${c.Z[i]}`;
  for (const a of cols) s += ` ${a[i] === null ? 'NaN' : String(a[i])}`;
  return s;
}

/** A file's points as rows (standard attributes of its format, then its extra bytes in order), by @vantage/las. */
export async function fileRows(file: string): Promise<{ rows: string[]; header: LasHeader }> {
  const r = await openPointFile(file);
  const out: string[] = [];
  try {
    const std = standardDimensions(r.header.pointFormat).map((d) => d.name);
    const extra = r.header.dimensions.filter((d) => d.extra).map((d) => d.name);
    for await (const c of r.chunks({ maxPoints: 100_000 })) {
      const cols = [...std, ...extra].map((n) => c.attributes[n] as ArrayLike<number>);
      for (let i = 0; i < c.count; i++) out.push(row(c, cols, i));
    }
    return { rows: out.sort(), header: r.header };
  } finally {
    await r.close();
  }
}

/** Generates, ingests and layers the scene (in a fresh temporary folder). */
export async function prepareScene(prefix: string): Promise<void> {
  tmp = fs.mkdtempSync(path.join(os.tmpdir(), prefix));
  storeDir = path.join(tmp, 'store');
  const scene = path.join(tmp, 'scene.las');
  await writeSceneLas(scene, { points: 60_000, seed: 11 });
  await ingest(storeDir, [scene], { id: 'site', maxLeafPoints: 8_000, workers: 1 });
  store = Store.open(storeDir, { create: false });
  // A layer covering the top two levels (deeper points: no-data, NaN in the float column).
  await writeLayer(store, 'site', 'marks', [{ name: 'rank', type: 'u16', value: (i) => i }, { name: 'half', type: 'f32', value: (i) => i / 2 }], 1);
  meta = store.getDataset('site')!;
}

export function dropScene(): void {
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
}

// The scene: 82 m square from (500000, 5400000); box corners on the 1 mm grid, so that laspy's integer box
// test and the store's real one agree.
export const BBOX = [500010, 5400015, -1000, 500050, 5400060, 1000];
