/**
 * Encoding of a rendered panorama for HTTP: the colour image through sharp (JPEG / WebP / PNG), the g-buffers
 * (depth float32 metres, id uint32) as gzip of their little-endian bytes through pako.
 *
 * gzip level 6 (pako's default), measured on a 2048 × 1024 depth buffer of the generated test scene
 * (tests/panorama-api.test.ts "g-buffer gzip levels" prints it): 8 388 608 B raw, level 1 378 807 B, level 6
 * 283 168 B (a quarter smaller) for 1.2–1.5× the time (469 vs 705 ms on 2 shared cores). 6 is kept: a
 * g-buffer is written once per key and cached on disk, where every later client reads the smaller file.
 * The gzip runs on a worker thread (encodeGBufferAsync): pako in the server's thread would stop it answering.
 */
import os from 'node:os';
import { promisify } from 'node:util';
import zlib from 'node:zlib';
import pako from 'pako';
import sharp from 'sharp';
import { WorkerPool } from '@vantage/workers';
import type { ImageFormat } from './params.ts';

export const GZIP_LEVEL = 6;
/** Quality default of JPEG / WebP (params.ts PANORAMA_DEFAULTS.quality is the same). */
export const DEFAULT_QUALITY = 85;

export const MEDIA_TYPES: Readonly<Record<ImageFormat, string>> = { jpeg: 'image/jpeg', webp: 'image/webp', png: 'image/png' };

/** RGB8 pixels (W·H·3) as an image file. mozjpeg off: libjpeg-turbo's plain encoder is several times faster. */
export async function encodeColor(rgb: Uint8Array, width: number, height: number, format: ImageFormat, quality = DEFAULT_QUALITY): Promise<Buffer> {
  if (rgb.length !== width * height * 3) throw new Error(`encodeColor: ${rgb.length} bytes is not ${width}×${height} RGB`);
  const img = sharp(Buffer.from(rgb.buffer, rgb.byteOffset, rgb.byteLength), { raw: { width, height, channels: 3 } });
  if (format === 'jpeg') return img.jpeg({ quality, mozjpeg: false, chromaSubsampling: '4:2:0' }).toBuffer();
  if (format === 'webp') return img.webp({ quality }).toBuffer();
  return img.png({ compressionLevel: 6 }).toBuffer();
}

/** The little-endian bytes of a float32 / uint32 buffer (a copy only on a big-endian CPU). */
function littleEndian(a: Float32Array | Uint32Array): Uint8Array {
  const bytes = new Uint8Array(a.buffer, a.byteOffset, a.byteLength);
  if (os.endianness() === 'LE') return bytes;
  const b = Buffer.from(bytes);
  b.swap32();
  return b;
}

/** A g-buffer as gzip (RFC 1952) of its little-endian bytes. */
export function encodeGBuffer(a: Float32Array | Uint32Array, level: Level = GZIP_LEVEL): Uint8Array {
  return pako.gzip(littleEndian(a), { level });
}

type Level = 1 | 2 | 3 | 4 | 5 | 6 | 7 | 8 | 9;
let gzipPool: WorkerPool<{ bytes: Uint8Array; level: number }, Uint8Array> | undefined;

/**
 * encodeGBuffer on a worker thread (one per process, started on first use, not keeping the process alive):
 * the server's event loop goes on answering meanwhile. The values are copied to the thread (the caller's
 * buffer stays usable).
 */
export function encodeGBufferAsync(a: Float32Array | Uint32Array, level: Level = GZIP_LEVEL): Promise<Uint8Array> {
  gzipPool ??= new WorkerPool({ source: new URL('./gzip-worker.ts', import.meta.url), size: 1, name: 'panorama gzip', unref: true });
  return gzipPool.run({ bytes: littleEndian(a), level });
}

/** The inverse of encodeGBuffer: `count` float32 (depth) or uint32 (id) values. */
export function decodeGBuffer(gz: Uint8Array, kind: 'depth' | 'id', count: number): Float32Array | Uint32Array {
  return valuesOf(pako.ungzip(gz), kind, count);
}

const gunzipCb = promisify(zlib.gunzip);

/** The same, decompressed on libuv's thread pool (node's zlib reads any gzip stream pako writes). */
export async function decodeGBufferAsync(gz: Uint8Array, kind: 'depth' | 'id', count: number): Promise<Float32Array | Uint32Array> {
  return valuesOf(await gunzipCb(gz), kind, count);
}

/** The raw little-endian bytes of a g-buffer file, decompressed off the event loop (a client without gzip). */
export function gunzipAsync(gz: Uint8Array): Promise<Buffer> {
  return gunzipCb(gz);
}

function valuesOf(raw: Uint8Array, kind: 'depth' | 'id', count: number): Float32Array | Uint32Array {
  if (raw.byteLength !== count * 4) throw new Error(`decodeGBuffer: ${raw.byteLength} bytes is not ${count} values`);
  const b = Buffer.from(raw.buffer, raw.byteOffset, raw.byteLength);
  if (os.endianness() !== 'LE') b.swap32();
  const copy = new ArrayBuffer(count * 4);
  new Uint8Array(copy).set(b);
  return kind === 'depth' ? new Float32Array(copy) : new Uint32Array(copy);
}

