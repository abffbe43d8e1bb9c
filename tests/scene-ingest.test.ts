/**
 * A generated scene ingested straight from the generator (`vantage ingest --scene`, packages/lod/src/scene-source.ts)
 * and the disk-space check every ingest makes before it starts (packages/lod/src/space.ts).
 */
import { spawnSync } from 'node:child_process';
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { createPointWriter, encodeRecords } from '@vantage/las';
import { ingest, parseSceneInput, sceneInputName, spaceNeeded } from '@vantage/lod';
import { describeScene, generateScenePart, sceneParts, sceneTruth } from '@vantage/scene';
import { Store } from '@vantage/store';
import { encodePdrf7, sceneHeader } from '../packages/lod/src/scene-source.ts';
import { REPO_ROOT, sharedData } from './data.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-scene-ingest-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));
const cli = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');

/** A small scene in several parts, so that parts are generated on both workers. */
const SCENE = { points: 500_000, seed: 3, partPoints: 120_000 };
const OPTS = { maxLeafPoints: 20_000, gridSize: 64, memory: 256 * 2 ** 20 };

/** The dataset's nodes: key, points and a hash of each payload. */
function nodesOf(storeDir: string): { meta: ReturnType<Store['listDatasets']>[number]; nodes: { key: string; points: number; payload: string | null }[] } {
  const store = Store.open(storeDir, { create: false });
  try {
    const meta = store.listDatasets()[0]!;
    const nodes = store.nodes(meta.id).map((n) => ({
      key: n.key, points: n.numPoints, payload: n.numPoints ? createHash('sha256').update(store.readNodePayload(meta.id, n)).digest('hex') : null,
    }));
    return { meta, nodes };
  } finally {
    store.close();
  }
}

function vantage(env: Record<string, string>, ...args: string[]): { code: number; stdout: string; stderr: string } {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', cwd: REPO_ROOT, env: { ...process.env, ...env }, timeout: 120_000, killSignal: 'SIGKILL' });
  return { code: r.status ?? -1, stdout: r.stdout, stderr: r.stderr };
}

describe('ingest of a generated scene, streamed from the generator', () => {
  it('names scene inputs and refuses bad ones, naming the field', () => {
    const name = sceneInputName(SCENE);
    expect(name).toBe('scene:500000,seed=3,part=120000');
    expect(parseSceneInput(name)).toEqual({ ...SCENE, epoch: 1 });
    expect(sceneInputName({ points: 1e9 })).toBe('scene:1000000000');
    expect(() => parseSceneInput('scene:12x')).toThrow(/points must be an integer/);
    expect(() => parseSceneInput('scene:100,epoch=3')).toThrow(/epoch must be 1 or 2, got "3"/);
    expect(() => parseSceneInput('scene:100,colour=red')).toThrow(/unknown scene option "colour"/);
  });

  it("plans heights that hold every point: the ground's dips and peaks between the model's samples, and the noise", () => {
    // The 300 M-point scene's lowest point lay 5.4 m under describeScene's minimum (the terrain sampled on a
    // 49 x 49 grid); the ingest warned of "stale header bounds" and grew its cube. The ground on a 10 m grid
    // (the truth the generator samples), with the noise's reach (15.5 m under, 120 m over), must lie inside.
    const scene = { points: 300_000_000 };
    const truth = sceneTruth(scene);
    const { min, max } = sceneHeader(sceneInputName(scene));
    const [x0, y0] = truth.info.origin, e = truth.info.extent;
    let lo = Infinity, hi = -Infinity;
    for (let x = x0; x <= x0 + e; x += 10) {
      for (let y = y0; y <= y0 + e; y += 10) {
        const z = truth.groundZ(x, y);
        if (z < lo) lo = z;
        if (z > hi) hi = z;
      }
    }
    expect(lo - 15.5).toBeGreaterThan(min[2]);
    expect(hi + 120).toBeLessThan(max[2]);
  }, 60_000);

  it('writes the records encodeRecords writes (PDRF 7)', () => {
    const h = sceneHeader('scene:50000');
    const out = new Uint8Array(50_000 * 36);
    for (const c of generateScenePart({ points: 50_000 }, 0, 50_000, 20_000)) {
      expect(Buffer.from(encodePdrf7(c, out))).toEqual(Buffer.from(encodeRecords(h, c)));
    }
  });

  it('gives the same nodes whatever the number of workers', async () => {
    const runs = [];
    for (const workers of [1, 2, 3]) {
      const dir = path.join(tmp, `workers-${workers}`);
      const r = await ingest(dir, [sceneInputName(SCENE)], { ...OPTS, workers });
      expect(r.dataset.pointCount).toBe(SCENE.points);
      // the planned bounds hold every point: no "stale header bounds" of a generated scene
      expect(r.warnings.filter((w) => /bounds/.test(w))).toEqual([]);
      expect(Object.keys(r.phases)).toEqual(expect.arrayContaining(['distribute', 'build', 'publish']));
      runs.push(nodesOf(dir).nodes);
    }
    expect(runs[0]!.length).toBeGreaterThan(20);
    expect(runs[1]).toEqual(runs[0]);
    expect(runs[2]).toEqual(runs[0]);
  }, 150_000);

  it('gives the nodes and metadata the same points ingested from a LAS file give', async () => {
    // The file `vantage generate` would write of these points, with the header bounds the scene input plans
    // its cube with (the scene model's, wider than the points'): the same cube, so the same nodes.
    const file = path.join(tmp, 'scene.las');
    const info = describeScene(SCENE);
    const { min, max } = sceneHeader(sceneInputName(SCENE));
    const w = await createPointWriter(file, {
      pointFormat: info.pointFormat, version: '1.4', scale: info.scale, offset: info.offset, crs: { ...info.crs, source: 'wkt' },
      generatingSoftware: 'vantage generate', systemIdentifier: 'vantage scene seed 3 epoch 1',
    });
    for (const p of sceneParts(SCENE, SCENE.partPoints)) for (const c of generateScenePart(SCENE, p.index, SCENE.partPoints)) await w.writeChunk(c);
    await w.close();
    const fd = fs.openSync(file, 'r+');
    const b = Buffer.alloc(48);
    [max[0], min[0], max[1], min[1], max[2], min[2]].forEach((v, i) => b.writeDoubleLE(v, i * 8));
    fs.writeSync(fd, b, 0, 48, 179); // LAS 1.4 header: max X, min X, max Y, min Y, max Z, min Z
    fs.closeSync(fd);

    await ingest(path.join(tmp, 'from-file'), [file], { ...OPTS, workers: 2, id: 'scene' });
    await ingest(path.join(tmp, 'from-scene'), [sceneInputName(SCENE)], { ...OPTS, workers: 2, id: 'scene' });
    const a = nodesOf(path.join(tmp, 'from-file')), s = nodesOf(path.join(tmp, 'from-scene'));
    expect(s.nodes).toEqual(a.nodes);
    for (const k of ['pointCount', 'nodeCount', 'depth', 'bytes', 'min', 'max', 'scale', 'offset', 'cubeMin', 'cubeBits', 'dimensions', 'pointFormat', 'footprint'] as const) {
      expect(s.meta[k], k).toEqual(a.meta[k]);
    }
    expect(s.meta.crs.epsg).toBe(32632);
    expect(s.meta.crs.wkt).toBe(a.meta.crs.wkt);
    expect(s.meta.sources).toEqual(['scene:500000,seed=3,part=120000']);
  }, 150_000);
});

describe('disk space checked before an ingest starts', () => {
  it('refuses a scene the disk cannot hold, naming the folder, the bytes needed and the bytes free; nothing is left', async () => {
    const dir = path.join(tmp, 'small-disk');
    const need = spaceNeeded(1_000_000_000, 36);
    const err = await ingest(dir, [sceneInputName({ points: 1_000_000_000 })], { freeBytes: 5e9 }).catch((e: Error) => e);
    expect(err).toBeInstanceOf(Error);
    const msg = (err as Error).message;
    expect(msg).toContain(`not enough disk space in ${path.join(dir, 'tmp')}`);
    expect(msg).toContain(`${need.total.toLocaleString('en-US')} bytes`);
    expect(msg).toContain('5,000,000,000 bytes');
    // about 36 GB of spill and a dataset: far more than 5 GB
    expect(need.total).toBeGreaterThan(36e9);
    const store = Store.open(dir, { create: false });
    try {
      expect(store.listDatasets()).toEqual([]);
    } finally {
      store.close();
    }
    expect(fs.readdirSync(path.join(dir, 'tmp'))).toEqual([]);
  });

  it('checks file inputs too (their point counts are in the headers), and lets through what fits', async () => {
    const file = sharedData('pdal/autzen_trim.las');
    const dir = path.join(tmp, 'file-disk');
    await expect(ingest(dir, [file], { freeBytes: 1_000_000 })).rejects.toThrow(/not enough disk space in .*110,000 points of 34 B need about/);
    const fits = spaceNeeded(110_000, 34).total;
    const r = await ingest(dir, [file], { freeBytes: fits, workers: 1 });
    expect(r.dataset.pointCount).toBe(110_000);
  });
});

describe('vantage ingest --scene', () => {
  it('ingests a generated scene with no input file', () => {
    const dir = path.join(tmp, 'cli');
    const r = vantage({}, 'ingest', '--scene', '30k', '--seed', '2', '--into', dir, '--workers', '2', '--json');
    expect(r.code, r.stderr).toBe(0);
    const out = JSON.parse(r.stdout) as { datasets: { id: string; points: number; phases: Record<string, number> }[] };
    expect(out.datasets[0]).toMatchObject({ id: 'scene-30000-seed-2', points: 30_000 });
    expect(out.datasets[0]!.phases.distribute).toBeGreaterThan(0);
    expect(nodesOf(dir).meta.sources).toEqual(['scene:30000,seed=2']);
  });

  it('refuses what makes no sense, and a disk too small, in one line', () => {
    const dir = path.join(tmp, 'cli-bad');
    const both = vantage({}, 'ingest', sharedData('pdal/autzen_trim.las'), '--scene', '1M', '--into', dir);
    expect(both.code).toBe(1);
    expect(both.stderr).toMatch(/--scene generates the input: give it or LAS\/LAZ files, not both/);
    const none = vantage({}, 'ingest', '--into', dir);
    expect(none.stderr).toMatch(/give the LAS\/LAZ files to ingest, or --scene <points>/);
    expect(vantage({}, 'ingest', '--scene', 'lots', '--into', dir).stderr).toMatch(/--scene.*"lots" is not a count/);
    expect(vantage({}, 'ingest', '--seed', '3', sharedData('pdal/autzen_trim.las'), '--into', dir).stderr).toMatch(/--seed is an option of --scene/);
    const disk = vantage({ VANTAGE_FREE_BYTES: '1000000' }, 'ingest', '--scene', '1B', '--into', dir);
    expect(disk.code).toBe(1);
    expect(disk.stderr).toMatch(/not enough disk space in .*1,000,000,000 points of 36 B need about .* and 1\.0 MiB \(1,000,000 bytes\) are free/);
    expect(disk.stderr).not.toMatch(/\n\s+at /); // no stack trace
  });
});
