/**
 * The outlier plan end to end on real files: identical to PCL (pcl.js) and to the MANIFEST's reference
 * counts, and bit-identical whatever the package size, worker count or memory budget.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter, openPointFile, type PointChunk } from '@vantage/las';
import { Engine, applySettings, builtinRegistry } from '../src/index.ts';
import { REPO_ROOT, sharedData } from '../../../tests/data.ts';
import { loadPcl, makeCloud, pclRor, pclSor, type PclModule } from '../../wasm-kernels/test/pcljs.ts';
import { readXyz } from '../../wasm-kernels/test/lidar.ts';

const AUTZEN = sharedData('pdal/autzen_trim.las');
const AUTZEN_ORIGIN = [636000, 848900, 0];
const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-outliers-'));
const plan = JSON.parse(fs.readFileSync(path.join(REPO_ROOT, 'pipelines/outliers.json'), 'utf8'));
let pcl: PclModule;

beforeAll(async () => {
  pcl = await loadPcl();
});
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

async function readAll(file: string): Promise<{ records: Buffer; cls: Uint8Array; chunk: PointChunk[] }> {
  const r = await openPointFile(file);
  const parts: Buffer[] = [];
  for await (const b of r.records()) parts.push(Buffer.from(b.data));
  const chunk: PointChunk[] = [];
  for await (const c of r.chunks()) chunk.push(c);
  await r.close();
  const cls = new Uint8Array(chunk.reduce((a, c) => a + c.count, 0));
  let o = 0;
  for (const c of chunk) { cls.set(c.attributes.classification as Uint8Array, o); o += c.count; }
  return { records: Buffer.concat(parts), cls, chunk };
}

async function run(settings: string[], opts: { threads?: number; memoryBudget?: number } = {}) {
  const engine = new Engine({ registry: builtinRegistry(), threads: opts.threads ?? 2, memoryBudget: opts.memoryBudget });
  try {
    return await engine.start(applySettings(plan, settings)).done;
  } finally {
    await engine.close();
  }
}

describe('pipelines/outliers.json', () => {
  it('marks exactly PCL\'s statistical outliers with class 7 and changes nothing else', async () => {
    const out = path.join(tmp, 'sor.las');
    const s = await run([`read.path=${AUTZEN}`, `write.path=${out}`, `outliers.origin=${JSON.stringify(AUTZEN_ORIGIN)}`]);
    expect(s.results.outliers).toMatchObject({ outliers: 4133, kept: 105_867 });
    expect(s.results.outliers.mean as number).toBeCloseTo(2.81656, 4);
    expect(s.results.outliers.stddev as number).toBeCloseTo(1.2853, 4);
    const src = await readAll(AUTZEN), dst = await readAll(out);
    const ref = pclSor(pcl, makeCloud(pcl, await readXyz(AUTZEN, AUTZEN_ORIGIN)), 8, 2);
    const marked = [...dst.cls.keys()].filter((i) => dst.cls[i] === 7);
    expect(marked).toEqual([...ref.removed]);
    // Every byte of every record is the source's, except the class byte of the outliers (PDRF 3: offset 15, low 5 bits).
    const rl = 34;
    expect(dst.records.length).toBe(src.records.length);
    const a = Buffer.from(src.records), b = Buffer.from(dst.records);
    for (const i of marked) { a[i * rl + 15] &= 0xe0; b[i * rl + 15] &= 0xe0; }
    expect(a.equals(b)).toBe(true);
  }, 120_000);

  it('gives bit-identical output for any package size, worker count and memory budget', async () => {
    const file = sharedData('lidr/Megaplot.laz');
    const outs: Buffer[] = [];
    const cases = [
      { pkg: 65536, threads: 2 },
      { pkg: 3000, threads: 1 },
      { pkg: 20_000, threads: 3, memoryBudget: 8 << 20 }, // small budget: the spool goes to disk
    ];
    for (const [i, c] of cases.entries()) {
      const out = path.join(tmp, `det-${i}.las`);
      const s = await run([`read.path=${file}`, `write.path=${out}`, `outliers.distances=true`, `outliers.k=12`], { threads: c.threads, memoryBudget: c.memoryBudget });
      expect(s.results.write.points).toBe(81_590);
      if (c.memoryBudget) expect(s.results.outliers.spilledBytes as number).toBeGreaterThan(0);
      outs.push((await readAll(out)).records);
      fs.rmSync(out);
    }
    expect(outs[1].equals(outs[0])).toBe(true);
    expect(outs[2].equals(outs[0])).toBe(true);
  }, 180_000);

  it('radius outliers equal PCL RadiusOutlierRemoval; drop removes them', async () => {
    const out = path.join(tmp, 'ror.las');
    const s = await run([`read.path=${AUTZEN}`, `write.path=${out}`, `outliers.origin=${JSON.stringify(AUTZEN_ORIGIN)}`,
      'outliers.method=radius', 'outliers.radius=3', 'outliers.minNeighbors=4', 'outliers.action=drop']);
    expect(s.results.outliers).toMatchObject({ kept: 88_149 });
    const ref = pclRor(pcl, makeCloud(pcl, await readXyz(AUTZEN, AUTZEN_ORIGIN)), 3, 4);
    expect(ref.kept.length).toBe(88_149);
    const src = await readAll(AUTZEN), dst = await readAll(out);
    const rl = 34;
    const expected = Buffer.concat([...ref.kept].map((i) => src.records.subarray(i * rl, (i + 1) * rl)));
    expect(dst.records.equals(expected)).toBe(true);
  }, 120_000);

  it('runs on a cloud of fewer tiles than worker lanes (a small file: one tile)', async () => {
    // A 40 × 40 grid, 1 m apart, and five points tens of metres away: lanes that found no tile left after
    // waiting at their checkpoint once took an undefined tile ("reading 'rect'").
    const far: [number, number, number][] = [[-60, 20, 0], [100, 20, 5], [20, -70, 0], [20, 110, -5], [20, 20, 80]];
    const n = 1600 + far.length;
    const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
    for (let i = 0; i < 1600; i++) { X[i] = (i % 40) * 100; Y[i] = Math.floor(i / 40) * 100; }
    far.forEach(([x, y, z], j) => { X[1600 + j] = x * 100; Y[1600 + j] = y * 100; Z[1600 + j] = z * 100; });
    const file = path.join(tmp, 'small.las'), out = path.join(tmp, 'small-sor.las');
    const w = await createPointWriter(file, { pointFormat: 0, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [0, 0, 0] });
    await w.writeChunk({ count: n, X, Y, Z, attributes: {} });
    await w.close();
    for (const threads of [1, 2, 3]) {
      const s = await run([`read.path=${file}`, `write.path=${out}`], { threads });
      expect(s.results.outliers).toMatchObject({ outliers: far.length, kept: 1600 });
      const marked = [...(await readAll(out)).cls.entries()].filter(([, c]) => c === 7).map(([i]) => i);
      expect(marked).toEqual(far.map((_, j) => 1600 + j));
    }
  }, 120_000);

  it('LAZ in, LAZ out; a flag attribute becomes an extra-bytes dimension', async () => {
    const out = path.join(tmp, 'flag.laz');
    const s = await run([`read.path=${sharedData('pdal/autzen_trim.laz')}`, `write.path=${out}`, 'outliers.action=flag', `outliers.origin=${JSON.stringify(AUTZEN_ORIGIN)}`]);
    expect(s.results.outliers).toMatchObject({ outliers: 4133 });
    const r = await openPointFile(out);
    expect(r.header.compressed).toBe(true);
    expect(r.header.extraBytes.map((e) => e.name)).toEqual(['outlier']);
    let flagged = 0;
    for await (const c of r.chunks()) for (const f of c.attributes.outlier as Uint8Array) flagged += f;
    await r.close();
    expect(flagged).toBe(4133);
  }, 120_000);
});
