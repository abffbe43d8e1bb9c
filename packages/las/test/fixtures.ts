/** Crafted LAS/LAZ files of real-world shapes, written with the project's own writer (shared by las, lod and CLI tests). */
import { readFileSync, writeFileSync } from 'node:fs';
import { createPointWriter } from '../src/index.ts';

export interface StaleBoundsFile {
  path: string;
  points: number;
  /** Lowest point's z, and the z minimum the header claims instead. */
  lowestZ: number;
  headerZMin: number;
}

/**
 * A LAS 1.2 (PDRF 1) file like a public airborne sample: a ground surface at z 100–110 and a few hundred
 * low-noise points (class 7) 41.2 below it, with a header z minimum that ignores the noise (stale bounds).
 * `.laz` paths are compressed (laz-encode, chunk size `chunk`).
 */
export async function staleBoundsFile(path: string, opts: { side?: number; noise?: number; chunk?: number } = {}): Promise<StaleBoundsFile> {
  const side = opts.side ?? 60, noise = opts.noise ?? 300;
  const n = side * side + noise;
  const X = new Int32Array(n), Y = new Int32Array(n), Z = new Int32Array(n);
  const cls = new Uint8Array(n), intensity = new Uint16Array(n), gps = new Float64Array(n);
  // scale 0.01, offset (500000, 4000000, 0): z 100 m is 10000 on the grid
  for (let i = 0; i < side * side; i++) {
    X[i] = (i % side) * 50; Y[i] = Math.floor(i / side) * 50;
    Z[i] = 10000 + ((i * 7919) % 1000); cls[i] = 2; intensity[i] = i & 0xffff; gps[i] = 1000 + i * 1e-3;
  }
  for (let j = 0, i = side * side; i < n; i++, j++) {
    X[i] = (j * 37) % (side * 50); Y[i] = (j * 53) % (side * 50);
    Z[i] = 5880 + (j % 3); cls[i] = 7; gps[i] = 1000 + i * 1e-3;
  }
  const w = await createPointWriter(path, {
    pointFormat: 1, version: '1.2', scale: [0.01, 0.01, 0.01], offset: [500000, 4000000, 0], lazChunkSize: opts.chunk,
  });
  await w.writeChunk({ count: n, X, Y, Z, attributes: { classification: cls, intensity, gpsTime: gps, returnNumber: new Uint8Array(n).fill(1), numberOfReturns: new Uint8Array(n).fill(1) } });
  await w.close();
  // The writer computed the true bounds; put the stale z minimum in their place.
  const headerZMin = 100;
  patchF64(path, 219, headerZMin);
  return { path, points: n, lowestZ: 58.8, headerZMin };
}

export function patchF64(path: string, at: number, v: number): void {
  const b = readFileSync(path);
  b.writeDoubleLE(v, at);
  writeFileSync(path, b);
}

/**
 * An old LASzip-1.x-style pointwise LAZ (compressor 1, no chunk-table offset, no chunk table) made from a
 * chunked LAZ of one chunk: pointwise coding is that chunk's coding, without the pointer and the table.
 */
export function pointwiseFromSingleChunk(chunked: string, out: string): void {
  const b = readFileSync(chunked);
  const data = b.readUInt32LE(96);
  const table = Number(b.readBigInt64LE(data));
  const lz = b.indexOf('laszip encoded', 0, 'latin1') - 2 + 54; // VLR payload
  if (b.readUInt32LE(lz + 12) < b.readUInt32LE(107)) throw new Error(`${chunked} has more than one chunk`);
  const res = Buffer.concat([b.subarray(0, data), b.subarray(data + 8, table)]);
  res.writeUInt16LE(1, lz); // compressor: pointwise
  res.writeUInt32LE(0, lz + 12); // chunk size: none
  res[lz + 4] = 1; res[lz + 5] = 2; // as LASzip 1.2 wrote it
  writeFileSync(out, res);
}
