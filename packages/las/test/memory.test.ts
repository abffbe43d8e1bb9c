import { afterEach, describe, expect, it, vi } from 'vitest';
import { open } from 'node:fs/promises';
import { statSync } from 'node:fs';
import { sharedData } from '../../../tests/data.ts';
import { openPointFile } from '../src/index.ts';

async function spyReads() {
  const fh = await open(sharedData('pdal/mvk-thin.las'));
  const proto = Object.getPrototypeOf(fh) as { read: (...a: unknown[]) => unknown };
  await fh.close();
  const sizes: number[] = [];
  const orig = proto.read;
  const spy = vi.spyOn(proto, 'read').mockImplementation(function (this: unknown, ...args: unknown[]) {
    sizes.push(typeof args[2] === 'number' ? args[2] : (args[0] as Uint8Array).length);
    return orig.apply(this, args);
  });
  return { sizes, spy };
}

afterEach(() => vi.restoreAllMocks());

describe('bounded memory', () => {
  it('LAZ is read one chunk at a time: no single read above ~1 MB, never the whole file', async () => {
    const f = sharedData('pdal/las_with_several_extra_byte_bloc.laz');
    const size = statSync(f).size;
    const { sizes } = await spyReads();
    const r = await openPointFile(f);
    let n = 0, batches = 0, maxBatch = 0;
    for await (const c of r.records()) { n += c.count; batches++; maxBatch = Math.max(maxBatch, c.count); }
    await r.close();
    expect(n).toBe(697_721);
    expect(batches).toBe(r.lazChunks!.length);
    expect(maxBatch).toBeLessThanOrEqual(50_000);
    expect(Math.max(...sizes)).toBeLessThan(1024 * 1024);
    expect(Math.max(...sizes)).toBeLessThan(size / 2);
    // total bytes read is about the file size (each chunk read once)
    expect(sizes.reduce((s, v) => s + v, 0)).toBeLessThan(size * 1.05);
  });

  it('LAZ chunks larger than maxPoints are split (COPC variable chunks)', async () => {
    const r = await openPointFile(sharedData('pdal/lone-star.copc.laz'));
    let n = 0, max = 0;
    for await (const c of r.chunks({ maxPoints: 5000 })) { n += c.count; max = Math.max(max, c.count); }
    await r.close();
    expect(n).toBe(518_862);
    expect(max).toBeLessThanOrEqual(5000);
  });

  it('LAS reads in bounded batches of maxPoints', async () => {
    const { sizes } = await spyReads();
    const r = await openPointFile(sharedData('pdal/autzen_trim.las'));
    let n = 0;
    for await (const c of r.chunks({ maxPoints: 10_000 })) { n += c.count; expect(c.count).toBeLessThanOrEqual(10_000); }
    await r.close();
    expect(n).toBe(110_000);
    expect(Math.max(...sizes)).toBeLessThanOrEqual(10_000 * 34);
  });
});
