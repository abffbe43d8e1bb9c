/** LASzip chunk table decoding: IntegerCompressor(32 bits, 2 contexts) over the arithmetic decoder. */
import { ArithmeticDecoder, IntegerDecompressor } from './arithdec.ts';

/** Decode the compressed part of a LASzip chunk table (after its 8-byte version/count prefix). */
export function decodeChunkTable(buf: Uint8Array, numberOfChunks: number, variable: boolean): { bytes: number[]; points: number[]; consumed: number } {
  const dec = new ArithmeticDecoder(buf);
  const ic = new IntegerDecompressor(dec, 32, 2);
  const bytes: number[] = new Array(numberOfChunks);
  const points: number[] = new Array(numberOfChunks);
  let prevBytes = 0, prevPoints = 0;
  for (let i = 0; i < numberOfChunks; i++) {
    if (variable) points[i] = prevPoints = ic.decompress(prevPoints, 0);
    bytes[i] = prevBytes = ic.decompress(prevBytes, 1);
  }
  return { bytes, points, consumed: dec.position };
}
