/**
 * The store's files: where each lies in a store folder, what the payload writers write and where they say
 * it lies, and the decoding of what they wrote.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import zlib from 'node:zlib';
import { afterAll, describe, expect, it } from 'vitest';
import { LayerFileWriter, NodeFileWriter, StoreLayout, decodeLayerNode, decodeStoredLayer, layerFileIn, nodesFileIn } from '../src/index.ts';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-files-'));
afterAll(() => fs.rmSync(tmp, { recursive: true, force: true }));

describe('StoreLayout', () => {
  it('spells the folder layout', () => {
    const l = new StoreLayout('/s');
    expect([l.catalog, l.datasets, l.tmp]).toEqual(['/s/catalog.sqlite', '/s/datasets', '/s/tmp']);
    expect(l.nodesFile('a@1')).toBe('/s/datasets/a@1/nodes.bin');
    expect(l.layer('a@1', 'h', '2')).toBe('/s/datasets/a@1/layers/h@2');
    expect(layerFileIn(l.layer('a@1', 'h', '2'))).toBe('/s/datasets/a@1/layers/h@2/layer.bin');
    expect(l.layerWork('9-x', 'h')).toBe('/s/tmp/9-x-layer-h');
    expect(l.ingestWork('ingest-a')).toMatch(new RegExp(`^/s/tmp/${process.pid}-[0-9a-z]+-ingest-a$`));
  });
});

describe('NodeFileWriter', () => {
  it('writes payloads one after the other into nodes.bin of a folder it makes; each range says where its payload lies', () => {
    const dir = path.join(tmp, 'built', 'out');
    const f = new NodeFileWriter(dir);
    const a = f.append(Uint8Array.of(1, 2, 3)), b = f.append(Uint8Array.of(4, 5));
    f.finish();
    expect([a, b]).toEqual([{ byteOffset: 0, byteSize: 3 }, { byteOffset: 3, byteSize: 2 }]);
    expect(f.bytes).toBe(5);
    expect([...fs.readFileSync(nodesFileIn(dir))]).toEqual([1, 2, 3, 4, 5]);
  });
});

describe('LayerFileWriter', () => {
  it('writes node payloads one after the other; each record says where its payload lies', () => {
    const f = new LayerFileWriter(tmp);
    f.append({ key: 'r', numPoints: 2 }, { h: Float32Array.of(1, 2) });
    f.append({ key: 'r1', numPoints: 3 }, { h: Float32Array.of(3, 4, 5) });
    f.finish();
    const bytes = fs.readFileSync(path.join(tmp, 'layer.bin'));
    expect(f.bytes).toBe(bytes.length);
    expect(f.records.map((r) => [r.key, r.numPoints, r.byteOffset])).toEqual([['r', 2, 0], ['r1', 3, f.records[0].byteSize]]);
    const second = f.records[1];
    const stored = bytes.subarray(second.byteOffset, second.byteOffset + second.byteSize);
    const decoded = decodeLayerNode(new Uint8Array(zlib.brotliDecompressSync(stored)));
    expect(decoded.count).toBe(3);
    expect([...(decoded.attributes.h as Float32Array)]).toEqual([3, 4, 5]);
    expect(decodeStoredLayer(stored)).toEqual(decoded);
  });
});
