/**
 * The decoded-node cache: least recently used nodes go when the byte budget is passed (never those a render
 * in progress pinned), colours count in the budget, loads of one node at the same time are one load, extra
 * columns are added once.
 */
import { describe, expect, it } from 'vitest';
import type { DatasetMeta, NodeRecord } from '@vantage/store';
import { NodeCache, type DatasetHandle, type NodeLoader } from '../src/cache.ts';
import type { NodeLoadTask } from '../src/decode.ts';

/** A loader double (the real one is the worker pool, exercised by render.test.ts): n points per node, counted. */
function loader(n: number) {
  const calls: NodeLoadTask[] = [];
  const l: NodeLoader & { calls: NodeLoadTask[] } = {
    calls,
    async node(t) {
      calls.push(t);
      await new Promise((r) => setTimeout(r, 5));
      const columns: Record<string, Uint8Array> = {};
      for (const d of t.dimensions) columns[d] = new Uint8Array(new SharedArrayBuffer(d === 'rgb' ? n * 3 : n));
      return { count: n, positions: t.positions ? new Float32Array(new SharedArrayBuffer(n * 12)) : null, columns, codes: null };
    },
    async layer() { throw new Error('no layers here'); },
  };
  return l;
}

const handle = {
  meta: { id: 'a', dir: 'a@1', scale: [1, 1, 1], offset: [0, 0, 0], dimensions: [{ name: 'red' }, { name: 'classification' }, { name: 'gpsTime' }] } as unknown as DatasetMeta,
  source: { files: { nodesFile: '/nowhere/nodes.bin' } }, nodes: new Map(), rgbShift: 8, layerVersions: new Map(), layerFiles: new Map(),
} as unknown as DatasetHandle;
const rec = (key: string, numPoints = 1000): NodeRecord => ({ key, level: key.length - 1, numPoints, byteOffset: 0, byteSize: 10, min: [0, 0, 0], max: [2, 2, 2], spacing: 1, geometricError: 1, childMask: 0 });
const PER_NODE = 1000 * (12 + 3 + 1); // positions, rgb, classification

describe('NodeCache', () => {
  it('keeps at most its byte budget, evicting the least recently used first', async () => {
    const l = loader(1000);
    const c = new NodeCache(PER_NODE * 3.5, l);
    for (const k of ['r0', 'r1', 'r2']) await c.node(handle, rec(k));
    await c.node(handle, rec('r0')); // r0 is now the most recent: r1 goes first
    await c.node(handle, rec('r3'));
    c.evict();
    expect(c.bytes).toBeLessThanOrEqual(c.maxBytes);
    expect(c.has(handle, rec('r1'))).toBe(false);
    expect(['r0', 'r2', 'r3'].every((k) => c.has(handle, rec(k)))).toBe(true);
    expect(l.calls.length).toBe(4);
    const again = await c.node(handle, rec('r1'));
    expect(again.loaded).toBe(true);
    expect(l.calls.length).toBe(5);
  });

  it('never evicts what a render pinned; evicts it once unpinned', async () => {
    const c = new NodeCache(PER_NODE * 1.5, loader(1000));
    const keys = ['a@1/r0', 'a@1/r1'];
    c.pin(keys);
    await c.node(handle, rec('r0'));
    await c.node(handle, rec('r1'));
    c.evict();
    expect(c.size).toBe(2);
    c.unpin(keys);
    expect(c.size).toBe(1);
    expect(c.bytes).toBeLessThanOrEqual(c.maxBytes);
  });

  it('counts colours per style key in the budget, made once', async () => {
    const c = new NodeCache(1e9, loader(1000));
    const { data } = await c.node(handle, rec('r0'));
    const before = c.bytes;
    let made = 0;
    const make = () => { made++; return new Uint32Array(1000); };
    const a = c.colours(data, 'style-1', make);
    expect(c.colours(data, 'style-1', make)).toBe(a);
    c.colours(data, 'style-2', make);
    expect(made).toBe(2);
    expect(c.bytes).toBe(before + 8000);
  });

  it('shares a load of the same node at the same time, and adds a missing column once', async () => {
    const l = loader(500);
    const c = new NodeCache(1e9, l);
    const [x, y] = await Promise.all([c.node(handle, rec('r0', 500)), c.node(handle, rec('r0', 500))]);
    expect(x.data).toBe(y.data);
    expect(l.calls.length).toBe(1);
    expect(l.calls[0].dimensions).toEqual(['rgb', 'classification']); // the base columns this dataset has
    await Promise.all([c.node(handle, rec('r0', 500), ['gpsTime']), c.node(handle, rec('r0', 500), ['gpsTime'])]);
    expect(l.calls.length).toBe(2);
    expect(l.calls[1]).toMatchObject({ dimensions: ['gpsTime'], positions: false });
    expect(x.data.columns.has('gpsTime')).toBe(true);
    expect(c.loads).toBe(1);
  });
});
