import zlib from 'node:zlib';

/** Planes shorter than this share their brotli block with the next one (a flush costs a few bytes). */
const MIN_BLOCK = 4096;

interface SyncHandle { writeSync(flush: number, input: Uint8Array, inOff: number, inLen: number, out: Uint8Array, outOff: number, outLen: number): void }

/**
 * Brotli of a node payload with a flush where each byte plane starts, so every plane gets entropy codes of
 * its own (at quality 2 one block's codes otherwise fit a mix of planes: 6.15 → 6.00 bytes/point on the
 * real bench data, 8.54 → 8.21 on the generated scene, at the same speed). Node's public zlib API flushes
 * only asynchronously (through the thread pool: 4 s more CPU per 6 M points), so this drives the stream's
 * handle synchronously the way zlib's own sync functions do; without that handle it compresses in one go.
 */
export function compressPlanes(bytes: Uint8Array, planes: number[], quality: number): Buffer {
  const params = {
    [zlib.constants.BROTLI_PARAM_QUALITY]: quality,
    [zlib.constants.BROTLI_PARAM_SIZE_HINT]: bytes.length,
    // The smallest window: byte planes of numbers have few long-range repeats, and short distances cost
    // fewer bits (6.39 → 6.15 bytes/point at quality 2, no slower).
    [zlib.constants.BROTLI_PARAM_LGWIN]: 10,
  };
  const z = zlib.createBrotliCompress({ params }) as unknown as { _handle?: SyncHandle; _writeState?: Uint32Array; close(): void };
  const handle = z._handle, state = z._writeState;
  if (typeof handle?.writeSync !== 'function' || !(state instanceof Uint32Array)) {
    z.close();
    return zlib.brotliCompressSync(bytes, { params });
  }
  try {
    const parts: Buffer[] = [];
    const out = Buffer.allocUnsafe(1 << 16);
    let from = 0;
    const write = (to: number, flush: number): void => {
      let inOff = from, inLen = to - from;
      for (;;) {
        handle.writeSync(flush, bytes, inOff, inLen, out, 0, out.length);
        const availOut = state[0], availIn = state[1];
        if (availOut < out.length) parts.push(Buffer.from(out.subarray(0, out.length - availOut)));
        inOff += inLen - availIn;
        inLen = availIn;
        if (availOut !== 0 && inLen === 0) break; // input taken and output not cut short
      }
      from = to;
    };
    for (const p of planes) if (p - from >= MIN_BLOCK && p < bytes.length) write(p, zlib.constants.BROTLI_OPERATION_FLUSH);
    write(bytes.length, zlib.constants.BROTLI_OPERATION_FINISH);
    return Buffer.concat(parts);
  } finally {
    z.close();
  }
}
