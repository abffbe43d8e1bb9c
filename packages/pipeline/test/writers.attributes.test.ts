/**
 * The units of writers.attributes on their own: a node's columns filled from packages (bbox-cut nodes keep
 * no-data where points were not read) and checked against the reader's X/Y hash (the layer file's writer is
 * @vantage/store's LayerFileWriter, tested there).
 */
import { describe, expect, it } from 'vitest';
import type { NodeRecord } from '@vantage/store';
import { HASH_SEED, hashXY, type SelectedNode } from '../src/nodes/dataset-selection.ts';
import { NodeFill } from '../src/nodes/writers.attributes.ts';
import type { PointPackage } from '../src/index.ts';

const record = (numPoints: number): NodeRecord => ({ key: 'r0', level: 1, numPoints, byteOffset: 0, byteSize: 0, min: [0, 0, 0], max: [1, 1, 1], spacing: 1, geometricError: 1 } as NodeRecord);
const pkg = (xs: number[], values: number[]): PointPackage => ({
  seq: 0, start: 0, count: xs.length, X: Int32Array.from(xs), Y: Int32Array.from(xs, (x) => -x), Z: new Int32Array(xs.length),
  attributes: { h: Float32Array.from(values) },
});
const cols = [{ name: 'h', type: 'f32' as const, noData: Number.NaN }];

describe('NodeFill', () => {
  it('puts the values of a bbox-cut node at the read points\' places, across packages, and no-data elsewhere', () => {
    // The node holds 5 points; the bbox read points 1, 3 and 4, with X 10, 30, 40.
    const node: SelectedNode = { record: record(5), count: 3, mask: Uint8Array.of(0, 1, 0, 1, 1) };
    node.check = hashXY(HASH_SEED, Int32Array.of(10, 30, 40), Int32Array.of(-10, -30, -40), 0, 3);
    const fill = new NodeFill(node, cols);
    const a = pkg([10, 30], [1.5, 3.5]), b = pkg([40, 99], [4.5, 9]);
    fill.take(a, [a.attributes.h], 0, 2);
    expect(fill.full).toBe(false);
    fill.take(b, [b.attributes.h], 0, 1);
    expect(fill.full).toBe(true);
    expect([...fill.finish().h]).toEqual([NaN, 1.5, NaN, 3.5, 4.5]);
  });

  it('refuses a node whose points came in another order than they were read', () => {
    const node: SelectedNode = { record: record(2), count: 2 };
    node.check = hashXY(HASH_SEED, Int32Array.of(1, 2), Int32Array.of(-1, -2), 0, 2);
    const fill = new NodeFill(node, cols);
    const p = pkg([2, 1], [0, 0]);
    fill.take(p, [p.attributes.h], 0, 2);
    expect(() => fill.finish()).toThrow(/node r0 arrive in another order/);
  });
});
