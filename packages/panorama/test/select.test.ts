/** LOD selection by angular error over synthetic trees: refinement near the position, the budget, two datasets. */
import { describe, expect, it } from 'vitest';
import type { NodeRecord } from '@vantage/store';
import { boxDistance, childKeys, selectNodes, type SelectTree } from '../src/select.ts';

/**
 * A full quadtree-like octree (4 children per node, the lower half in z) of `depth` levels over a square of
 * `side` metres from `min`: spacing halves per level, `per` points per node.
 */
function tree(min: [number, number], side: number, depth: number, per = 1000): SelectTree {
  const nodes = new Map<string, NodeRecord>();
  const add = (key: string, level: number, x: number, y: number, s: number): void => {
    const leaf = level === depth - 1;
    nodes.set(key, {
      key, level, numPoints: per, byteOffset: 0, byteSize: 0,
      min: [x, y, 0], max: [x + s, y + s, 10], spacing: side / 32 / 2 ** level,
      geometricError: leaf ? 0 : side / 32 / 2 ** level, childMask: leaf ? 0 : 0b01010101,
    });
    if (leaf) return;
    for (const k of [0, 2, 4, 6]) add(key + k, level + 1, x + (k & 4 ? s / 2 : 0), y + (k & 2 ? s / 2 : 0), s / 2);
  };
  add('r', 0, min[0], min[1], side);
  return { nodes };
}

const pixel = (2 * Math.PI) / 2048; // an equirect panorama 2048 px wide

describe('selectNodes', () => {
  it('refines near the position to the leaves, leaves far nodes coarse, and refines only where the error is over a pixel', () => {
    const t = tree([0, 0], 1024, 7);
    const position: [number, number, number] = [10, 10, 1.7];
    const s = selectNodes([t], { position, pixelAngle: pixel, budget: 1e12 });
    const deepest = s.nodes.filter((x) => x.node.level === 6);
    expect(deepest.length).toBeGreaterThan(0);
    // The leaves drawn are near the position (their parents' 1 m spacing is over a pixel only within 1 m / pixel
    // angle, 326 m); the far corner stays coarse.
    for (const x of deepest) expect(boxDistance(position, x.node.min, x.node.max)).toBeLessThan(1 / pixel);
    const far = s.nodes.filter((x) => boxDistance(position, x.node.min, x.node.max) > 900);
    expect(far.length).toBeGreaterThan(0);
    for (const x of far) expect(x.node.level).toBeLessThanOrEqual(4); // level 5 needs 2 m / 900 m > a pixel: no
    // Every node drawn besides the root fills a gap of more than a pixel: its parent's spacing over its distance.
    for (const x of s.nodes) {
      if (x.node.key === 'r') continue;
      const parent = t.nodes.get(x.node.key.slice(0, -1))!;
      expect(s.nodes.some((y) => y.node === parent)).toBe(true);
      expect(parent.spacing / Math.max(1, boxDistance(position, x.node.min, x.node.max))).toBeGreaterThan(pixel);
    }
    // And every child not drawn of a node drawn would fill less than a pixel (no budget limit here).
    const drawn = new Set(s.nodes.map((x) => x.node.key));
    for (const x of s.nodes) {
      for (const k of childKeys(x.node)) {
        if (drawn.has(k)) continue;
        const c = t.nodes.get(k)!;
        expect(x.node.spacing / Math.max(1, boxDistance(position, c.min, c.max))).toBeLessThanOrEqual(pixel);
      }
    }
    expect(s.truncated).toBe(false);
  });

  it('stays under the budget, keeping the largest errors: a smaller budget draws a subset, nearer nodes first', () => {
    const t = tree([0, 0], 1024, 7);
    const position: [number, number, number] = [500, 500, 1.7];
    const all = selectNodes([t], { position, pixelAngle: pixel, budget: 1e12 });
    const budget = Math.floor(all.points / 3);
    const s = selectNodes([t], { position, pixelAngle: pixel, budget });
    expect(s.points).toBeLessThanOrEqual(budget);
    expect(s.points).toBeGreaterThan(budget - 1000 * 4); // filled to within a few nodes
    expect(s.truncated).toBe(true);
    const big = new Set(all.nodes.map((x) => x.node.key));
    for (const x of s.nodes) expect(big.has(x.node.key)).toBe(true);
    const mean = (xs: { node: NodeRecord }[]) => xs.reduce((a, x) => a + boxDistance(position, x.node.min, x.node.max), 0) / xs.length;
    const dropped = all.nodes.filter((x) => !s.nodes.some((y) => y.node.key === x.node.key));
    expect(mean(s.nodes.filter((x) => x.node.level >= 4))).toBeLessThan(mean(dropped));
  });

  it('draws the roots even over the budget', () => {
    const s = selectNodes([tree([0, 0], 100, 3), tree([200, 0], 100, 3)], { position: [50, 50, 2], pixelAngle: pixel, budget: 10 });
    expect(s.nodes.map((x) => `${x.tree}${x.node.key}`)).toEqual(['0r', '1r']);
  });

  it('shares one budget over two datasets and refines the one the position is in', () => {
    const a = tree([0, 0], 512, 6), b = tree([600, 0], 512, 6);
    const position: [number, number, number] = [100, 256, 1.7];
    const s = selectNodes([a, b], { position, pixelAngle: pixel, budget: 60_000 });
    expect(s.points).toBeLessThanOrEqual(60_000);
    const levels = (k: number) => s.nodes.filter((x) => x.tree === k).map((x) => x.node.level);
    expect(levels(0)).toContain(0);
    expect(levels(1)).toContain(0);
    expect(Math.max(...levels(0))).toBeGreaterThan(Math.max(...levels(1)));
    // The nearer edge of b (600 m away) gets more than its root when the budget allows.
    const wide = selectNodes([a, b], { position, pixelAngle: pixel, budget: 1e12 });
    expect(wide.nodes.filter((x) => x.tree === 1).length).toBeGreaterThan(1);
  });
});
