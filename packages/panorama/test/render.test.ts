/**
 * PanoramaRenderer on a small generated store (2 datasets): points land where projectPoint says, the id
 * buffer names them (idLookup → point() gives their real position), warm renders read no node, ODS with
 * IPD 0 has identical eyes, hidden classes are not drawn.
 */
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { PanoramaInputError, PanoramaRenderer, idLookup, type RenderRequest, type Rendered } from '../src/index.ts';
import { projectPoint } from '../src/projection.ts';
import { ORIGIN, makeStore, type Fixture } from './fixture.ts';

let fx: Fixture;
let renderer: PanoramaRenderer;
beforeAll(async () => {
  fx = await makeStore(30_000, [[0, 0], [70, 0]]);
  renderer = new PanoramaRenderer(fx.store, { workers: 2 });
}, 120_000);
afterAll(async () => { await renderer?.close(); fx?.cleanup(); });

const position: [number, number, number] = [ORIGIN[0] + 1, ORIGIN[1] + 2, ORIGIN[2] + 1.7];

function request(over: Partial<RenderRequest> = {}): RenderRequest {
  return {
    projection: 'equirect', width: 1024, height: 512, position, heading: 30, ipd: 0.064,
    datasets: fx.datasets, style: { style: 'rgb', ramp: 'viridis', hidden: [] },
    // Tiny splats: every point covers the one pixel it projects into, so each can be found there.
    shape: 'square', size: 1e-6, edl: null, budget: 10_000_000, background: [0, 0, 0], ...over,
  };
}

/** The points of a render with their real positions (read back through point()). */
async function samplePoints(r: Rendered, every: number) {
  const out: { id: number; position: [number, number, number] }[] = [];
  for (const b of r.batches) {
    const ds = fx.datasets.find((d) => d.meta.id === b.dataset)!;
    for (let i = 0; i < b.count; i += every) out.push({ id: b.idBase + i + 1, position: (await renderer.point(ds, b.node, i)).position });
  }
  return out;
}

describe('PanoramaRenderer', () => {
  it('draws every point of both datasets at the pixel projectPoint gives (nearest wins), and its id names it', async () => {
    const r = await renderer.render(request());
    expect(r.stats.nodes).toBe(r.batches.length);
    expect(new Set(r.batches.map((b) => b.dataset))).toEqual(new Set(['a', 'b']));
    expect(r.stats.points).toBe(r.batches.reduce((a, b) => a + b.count, 0));
    expect(r.stats.points).toBeLessThanOrEqual(60_000);
    const pts = await samplePoints(r, 211);
    const W = r.view.width;
    let found = 0, hidden = 0;
    for (const p of pts) {
      const [pr] = projectPoint(r.view, p.position);
      if (!pr) continue;
      const px = Math.floor(pr.x), py = Math.floor(pr.y), k = py * W + px;
      expect(r.id[k]).toBeGreaterThan(0);
      // The point is in its pixel (or, within ~0.01 px of an edge, the neighbour: the kernel projects float32
      // offsets from the node's centre), at its depth ...
      let at = -1;
      for (let dy = -1; dy <= 1 && at < 0; dy++) for (let dx = -1; dx <= 1 && at < 0; dx++) {
        const q = (py + dy) * W + ((px + dx + W) % W);
        if (r.id[q] === p.id) at = q;
      }
      if (at >= 0) {
        found++;
        expect(Math.abs(r.depth[at] - pr.depth)).toBeLessThan(1e-3 * pr.depth + 1e-3);
      } else {
        // ... or a point as near or nearer won the pixel.
        hidden++;
        expect(r.depth[k]).toBeLessThanOrEqual(pr.depth * (1 + 1e-5) + 1e-4);
      }
    }
    expect(found).toBeGreaterThan(25);
    expect(found + hidden).toBe(pts.length);
  }, 60_000);

  it('an id from the buffer → idLookup → point() returns a point that projects into that pixel, with its attributes', async () => {
    const r = await renderer.render(request());
    let checked = 0;
    let exact = 0;
    for (let k = 0; k < r.id.length && checked < 50; k += 997) {
      if (!r.id[k]) continue;
      const hit = idLookup(r.batches, r.id[k])!;
      expect(hit).not.toBeNull();
      const p = await renderer.point(fx.datasets.find((d) => d.meta.id === hit.dataset)!, hit.node, hit.index);
      const [pr] = projectPoint(r.view, p.position);
      // The kernel projects float32 offsets from the node's centre: a point within ~0.01 px of a pixel edge may
      // land in the neighbour (the depth still agrees to a millimetre).
      const dx = Math.abs(Math.floor(pr.x) - (k % r.view.width)), dy = Math.abs(Math.floor(pr.y) - Math.floor(k / r.view.width));
      expect(Math.min(dx, r.view.width - dx)).toBeLessThanOrEqual(1);
      expect(dy).toBeLessThanOrEqual(1);
      if (dx === 0 && dy === 0) exact++;
      expect(Math.abs(pr.depth - r.depth[k])).toBeLessThan(1e-3 * pr.depth + 1e-3);
      expect(p.attributes.classification).toBeTypeOf('number');
      expect(p.attributes.gpsTime).toBeGreaterThanOrEqual(1e6);
      checked++;
    }
    expect(checked).toBeGreaterThan(20);
    expect(exact).toBeGreaterThanOrEqual(checked - 2);
    expect(idLookup(r.batches, 0)).toBeNull();
    expect(idLookup(r.batches, r.stats.points + 1)).toBeNull();
  }, 60_000);

  it('a warm render (nodes cached; a new heading, or a position seen before) reads no node', async () => {
    const other: [number, number, number] = [position[0] + 40, position[1] - 2, position[2]];
    await renderer.render(request());
    const cold = await renderer.render(request({ position: other }));
    expect(cold.stats.loadedNodes).toBeGreaterThan(0); // the second position needs finer nodes of the other dataset
    const before = renderer.cache.loads;
    for (const [heading, at] of [[200, other], [75, position]] as const) {
      const r = await renderer.render(request({ heading, position: [...at] }));
      expect(r.stats.loadedNodes).toBe(0);
      for (const s of ['select', 'load', 'colour', 'raster', 'edl', 'total'] as const) expect(r.stats.seconds[s]).toBeGreaterThanOrEqual(0);
    }
    expect(renderer.cache.loads).toBe(before);
  }, 60_000);

  it('ODS with IPD 0: both eyes are the same image (colour, depth and id)', async () => {
    const r = await renderer.render(request({ projection: 'ods', width: 512, height: 512, ipd: 0, edl: { strength: 1, radius: 1.4 }, size: 1 }));
    const half = (512 * 512) / 2;
    // Byte comparisons (vitest's toEqual walks typed arrays element by element: seconds for these sizes).
    const bytes = (a: ArrayBufferView, from: number, to: number) => Buffer.from(a.buffer, a.byteOffset + from, to - from);
    const eyesEqual = (a: Uint8Array | Float32Array | Uint32Array) => bytes(a, 0, a.byteLength / 2).equals(bytes(a, a.byteLength / 2, a.byteLength));
    expect(eyesEqual(r.id)).toBe(true);
    expect(eyesEqual(r.depth)).toBe(true);
    expect(eyesEqual(r.color)).toBe(true);
    expect(r.id.some((v) => v > 0)).toBe(true);
  }, 60_000);

  it('hidden classes are not drawn', async () => {
    const r = await renderer.render(request({ style: { style: 'classification', ramp: 'viridis', hidden: [6] } }));
    const seen = new Set<number>();
    let drawn = 0;
    for (let k = 0; k < r.id.length; k += 131) {
      if (!r.id[k]) continue;
      const hit = idLookup(r.batches, r.id[k])!;
      const p = await renderer.point(fx.datasets.find((d) => d.meta.id === hit.dataset)!, hit.node, hit.index);
      seen.add(p.attributes.classification!);
      drawn++;
    }
    expect(drawn).toBeGreaterThan(50);
    expect(seen.has(6)).toBe(false);
    expect(seen.has(2)).toBe(true);
  }, 60_000);

  it('viewpoints: a grid over both datasets where there are points, at ground + eye height; `at` gives the one there', async () => {
    const vps = await renderer.viewpoints(fx.datasets, { spacing: 20 });
    // Ground squares of 60 m at x 0 and 70 m (walls 10 m high stand on them): 20 m cells over 130 × 60 m.
    expect(vps.length).toBeGreaterThanOrEqual(12);
    for (const v of vps) {
      expect(v.ground).toBeCloseTo(ORIGIN[2], 1);
      expect(v.position[2]).toBeCloseTo(v.ground + 1.7, 6);
    }
    const [one, ...rest] = await renderer.viewpoints(fx.datasets, { at: [ORIGIN[0] + 72, ORIGIN[1] - 5], eyeHeight: 1.2 });
    expect(rest).toEqual([]);
    expect(one.position.slice(0, 2)).toEqual([ORIGIN[0] + 72, ORIGIN[1] - 5]);
    expect(one.position[2]).toBeCloseTo(ORIGIN[2] + 1.2, 1);
    expect(await renderer.viewpoints(fx.datasets, { at: [ORIGIN[0] + 5000, ORIGIN[1]] })).toEqual([]);
  }, 60_000);

  it('an aborted render rejects with the abort reason and leaves nothing pinned', async () => {
    const ac = new AbortController();
    ac.abort(new Error('client went away'));
    await expect(renderer.render(request(), ac.signal)).rejects.toThrow('client went away');
    const r = await renderer.render(request({ heading: 10 }));
    expect(r.stats.nodes).toBeGreaterThan(0);
  }, 60_000);

  it('a dataset in a CRS that cannot be reprojected here is refused, naming both CRSs', async () => {
    const other = { ...fx.datasets[1], meta: { ...fx.datasets[1].meta, crs: { epsg: 2056, source: 'geotiff' } } };
    const e = await renderer.render(request({ datasets: [fx.datasets[0], other] })).catch((x) => x);
    expect(e).toBeInstanceOf(PanoramaInputError);
    expect(e.param).toBe('datasets');
    expect(e.message).toContain('EPSG:2056');
    expect(e.message).toContain('EPSG:32632');
  });
});
