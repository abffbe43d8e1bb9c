/**
 * Splat sizes from the finest level drawn (levels.ts): the codes a node's points get against its children's and
 * grandchildren's tight boxes, the spacing table of a drawn node, and the codes the worker threads make for a
 * real store (each point's code names the boxes that hold it, found by brute force here).
 */
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import type { NodeRecord } from '@vantage/store';
import { CODE_NONE, TABLE_SIZE, cellBoxes, coder, spacingTable } from '../src/levels.ts';
import { PointRasterizer } from '@vantage/wasm-kernels';
import { PanoramaRenderer } from '../src/index.ts';
import { makeStore, type Fixture } from './fixture.ts';

const node = (key: string, min: number[], max: number[], spacing: number, childMask = 0): NodeRecord =>
  ({ key, level: key.length - 1, numPoints: 10, byteOffset: 0, byteSize: 1, min: min as never, max: max as never, spacing, geometricError: spacing, childMask });

// A root over [0, 10]³ with children in octants 0 (low x, y, z) and 7 (high), and a grandchild in octant 0 of child 0.
const tree = new Map<string, NodeRecord>([
  ['r', node('r', [0, 0, 0], [10, 10, 10], 4, 0b10000001)],
  ['r0', node('r0', [0, 0, 0], [4, 4, 4], 2, 0b1)],
  ['r7', node('r7', [6, 6, 6], [10, 10, 10], 2)],
  ['r00', node('r00', [0, 0, 0], [2, 2, 2], 1)],
]);

describe('levels', () => {
  it('codes a point by the child and grandchild boxes that hold it', () => {
    const code = coder(cellBoxes(tree, tree.get('r')!)!);
    expect(code(1, 1, 1)).toBe(0 * 9 + 0);
    expect(code(3, 3, 3)).toBe(0 * 9 + 8); // in r0's box, not in r00's
    expect(code(9, 9, 9)).toBe(7 * 9 + 8);
    expect(code(5, 5, 5)).toBe(CODE_NONE); // between the children's boxes
    expect(code(9, 1, 1)).toBe(CODE_NONE); // octant 4: no child there
    expect(code(4.5, 3, 3)).toBe(CODE_NONE); // in r0's cell but outside its tight box
    expect(cellBoxes(tree, tree.get('r7')!)).toBeUndefined(); // a leaf
  });

  it('finds the box when children are only on the high side of an axis', () => {
    const t = new Map<string, NodeRecord>([['r', node('r', [0, 0, 0], [10, 10, 10], 4, 1 << 7)], ['r7', node('r7', [5, 5, 5], [10, 10, 10], 2)]]);
    const code = coder(cellBoxes(t, t.get('r')!)!);
    expect(code(5, 5, 5)).toBe(7 * 9 + 8);
    expect(code(7, 7, 7)).toBe(7 * 9 + 8);
    expect(code(4.9, 7, 7)).toBe(CODE_NONE);
  });

  it('gives each code the spacing of the points drawn in the box it names: the deepest drawn node\'s, or sparser', () => {
    const r = tree.get('r')!;
    // Dense nodes: 10 points each here, but as if 100 per square metre (the nominal spacing rules).
    const dense = () => new Uint32Array(TABLE_SIZE);
    const dt = new Map([...tree].map(([k, n]) => [k, { ...n, numPoints: 100 * 16 * 16 }]));
    expect(spacingTable(dt, dt.get('r')!, new Set(['r']), dense)).toBeUndefined();
    const t1 = spacingTable(dt, dt.get('r')!, new Set(['r', 'r0']), dense)!;
    expect([t1[0], t1[8], t1[7 * 9 + 8], t1[CODE_NONE]]).toEqual([2, 2, 4, 4]);
    const t2 = spacingTable(dt, dt.get('r')!, new Set(['r', 'r0', 'r00', 'r7']), dense)!;
    expect([t2[0], t2[8], t2[7 * 9 + 8], t2[CODE_NONE]]).toEqual([1, 2, 2, 4]);
    // Sparse ones, measured: r0 (16 m² face) with 10 points and the root's 22 there: √2 · sqrt(16 / 32) = 1 m,
    // under r0's nominal 2 m, which holds; with 4 points in all, √2 · sqrt(16 / 4) = 2.83 m (under the root's 4).
    const counts = new Uint32Array(TABLE_SIZE); counts[0 * 9 + 8] = 22;
    const t3 = spacingTable(tree, r, new Set(['r', 'r0']), (k) => (k === 'r' ? counts : null))!;
    expect(t3[8]).toBe(2);
    const sparse = new Map(tree); sparse.set('r0', { ...tree.get('r0')!, numPoints: 4 });
    const t4 = spacingTable(sparse, sparse.get('r')!, new Set(['r', 'r0']), (k) => (k === 'r' ? new Uint32Array(TABLE_SIZE) : null))!;
    expect(t4[8]).toBeCloseTo(Math.SQRT2 * 2, 5);
    expect(t4[0]).toBeCloseTo(Math.SQRT2 * 2, 5);
    // ... and never over the spacing it refines (1 point: √2 · 4 m, capped at the root's 4 m).
    sparse.set('r0', { ...tree.get('r0')!, numPoints: 1 });
    expect(spacingTable(sparse, sparse.get('r')!, new Set(['r', 'r0']), (k) => (k === 'r' ? new Uint32Array(TABLE_SIZE) : null))![8]).toBe(4);
  });

  describe('on a real store', () => {
    let fx: Fixture;
    let renderer: PanoramaRenderer;
    beforeAll(async () => {
      fx = await makeStore(30_000);
      renderer = new PanoramaRenderer(fx.store, { workers: 2 });
    }, 120_000);
    afterAll(async () => { await renderer?.close(); fx?.cleanup(); });

    it('codes every point of an inner node by the boxes that hold it (worker threads)', async () => {
      const h = await (renderer as any).handles.get(fx.datasets[0]);
      const nodes: Map<string, NodeRecord> = h.nodes;
      const inner = [...nodes.values()].filter((n) => n.childMask && n.numPoints > 0);
      expect(inner.length).toBeGreaterThan(2);
      // Positions come back as float32 offsets from the node's centre (1e-5 m here): boxes grown / shrunk by 1 mm.
      const inBox = (p: number[], n: NodeRecord | undefined, e: number) => !!n && n.numPoints > 0 && [0, 1, 2].every((k) => p[k] >= n.min[k] - e && p[k] <= n.max[k] + e);
      let coded = 0, checked = 0;
      for (const n of inner) {
        const d = (await renderer.cache.node(h, n)).data;
        expect(d.codes!.length).toBe(d.count);
        for (let i = 0; i < d.count; i += 7) {
          // float32 offsets from the centre: compare away from the box faces.
          const p = [0, 1, 2].map((k) => d.positions[3 * i + k] + d.centre[k]);
          const c = d.codes![i];
          if (c === CODE_NONE) expect([0, 1, 2, 3, 4, 5, 6, 7].filter((k) => inBox(p, nodes.get(n.key + k), -1e-3)), `${n.key} point ${i}`).toEqual([]);
          else {
            const child = nodes.get(n.key + Math.floor(c / 9));
            expect(inBox(p, child, 1e-3), `${n.key} point ${i}`).toBe(true);
            if (c % 9 < 8) expect(inBox(p, nodes.get(child!.key + (c % 9)), 1e-3)).toBe(true);
            else expect([0, 1, 2, 3, 4, 5, 6, 7].filter((k) => inBox(p, nodes.get(child!.key + k), -1e-3))).toEqual([]);
            coded++;
          }
          checked++;
        }
      }
      expect(coded).toBeGreaterThan(checked / 4);
    });

    it('renders with those sizes: the engine\'s image is the kernel\'s with the tables, and the root wins fewer pixels than with its own spacing, no holes', async () => {
      const m = fx.datasets[0].meta;
      const req = {
        projection: 'equirect' as const, width: 1024, height: 512, position: [(m.min[0] + m.max[0]) / 2 + 1, (m.min[1] + m.max[1]) / 2 + 2, m.min[2] + 1.7] as [number, number, number],
        heading: 0, ipd: 0.064, datasets: fx.datasets, style: { style: 'rgb' as const, ramp: 'viridis' as const, hidden: [] }, shape: 'round' as const,
        size: 1, edl: null, budget: 10_000_000, background: [0, 0, 0] as [number, number, number],
      };
      const r = await renderer.render(req);
      const h = await (renderer as any).handles.get(fx.datasets[0]);
      const drawn = new Set(r.batches.map((b) => b.node));
      const k = await PointRasterizer.create();
      const again = (levels: boolean) => {
        k.begin({ view: r.view, background: req.background, shape: req.shape, size: req.size, edl: null });
        for (const b of r.batches) {
          const rec = h.nodes.get(b.node), d = renderer.cache['entries'].get(`${m.dir}/${b.node}`);
          const table = levels && d.codes ? spacingTable(h.nodes, rec, drawn, (key) => renderer.cache['entries'].get(`${m.dir}/${key}`)?.codeCounts) : undefined;
          const colors = [...d.colours.values()][0];
          k.draw({ positions: d.positions, colors, origin: d.centre, spacing: rec.spacing, idBase: b.idBase, sizes: table && { codes: d.codes, spacings: table } });
        }
        return k.finish();
      };
      const withLevels = again(true), own = again(false);
      expect(Buffer.from(withLevels.id.buffer).equals(Buffer.from(r.id.buffer))).toBe(true);
      // Pixels won by the root's points: drawn with its children and grandchildren below, its splats are what the
      // tables shrink the most (its own spacing is 4x its grandchildren's).
      const root = r.batches.find((b) => b.node === 'r')!;
      expect(r.batches.some((b) => b.node.length === 3)).toBe(true);
      const wins = (ids: Uint32Array) => ids.filter((id) => id > root.idBase && id <= root.idBase + root.count).length;
      // (This scene's points are uniform random, sparser than the deeper nodes' grids: the measured spacing rules.)
      expect(wins(withLevels.id)).toBeLessThan(0.97 * wins(own.id));
      // ... and the image is as full (no holes: the finer points fill what the coarse splats no longer cover).
      const empty = (ids: Uint32Array) => ids.filter((id) => id === 0).length;
      expect(empty(withLevels.id)).toBeLessThan(empty(own.id) + 0.02 * r.id.length);
    });
  });
});
