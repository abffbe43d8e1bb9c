import { describe, expect, it } from 'vitest';
import { buildTree } from '../src/build.ts';
import { rng } from '../../../tests/random.ts';


describe('octree builder', () => {
  it('puts every point in exactly one node, inside the node cube, with subsampled inner nodes', () => {
    const n = 200_000;
    const r = rng(3);
    const bits = 16;
    const x = new Int32Array(n), y = new Int32Array(n), z = new Int32Array(n);
    for (let i = 0; i < n; i++) {
      x[i] = Math.floor(r() * 2 ** bits); y[i] = Math.floor(r() * 2 ** bits);
      z[i] = Math.floor(2 ** 12 + Math.sin(x[i] / 5000) * 1000 + r() * 50); // a surface
    }
    const nodes = buildTree({ x, y, z, count: n, rootKey: 'r', rootLevel: 0, sideBits: bits, gridSize: 64, shouldSplit: (_k, c) => c > 10_000 });
    const seen = new Uint8Array(n);
    let outside = 0;
    for (const node of nodes) {
      const side = 2 ** node.sideBits;
      let ox = 0, oy = 0, oz = 0;
      for (let i = 1; i < node.key.length; i++) {
        const d = Number(node.key[i]); const s = 2 ** (bits - i);
        if (d & 4) ox += s; if (d & 2) oy += s; if (d & 1) oz += s;
      }
      for (const p of node.points) {
        seen[p]++;
        if (!(x[p] >= ox && x[p] < ox + side && y[p] >= oy && y[p] < oy + side && z[p] >= oz && z[p] < oz + side)) outside++;
      }
      if (!node.leaf) expect(node.points.length).toBeLessThanOrEqual(64 * 64 * 64);
      else expect(node.points.length).toBeLessThanOrEqual(10_000);
    }
    expect(outside).toBe(0);
    expect(seen.every((v) => v === 1)).toBe(true);
    const root = nodes.find((nd) => nd.key === 'r')!;
    // The root subsample covers the whole extent: every quarter of the area has points.
    const quads = new Set([...root.points].map((p) => (x[p] >> (bits - 1)) * 2 + (y[p] >> (bits - 1))));
    expect(quads.size).toBe(4);
    expect(root.points.length).toBeGreaterThan(1000);
  });
});
