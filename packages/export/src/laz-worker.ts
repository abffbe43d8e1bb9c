/** Worker thread of LazCompressPool: compresses LAZ chunks (one task at a time), one encoder per layout. */
import { LazEncoder } from '@vantage/laz-encode';
import { serveTasks } from '@vantage/workers';
import type { LazTask } from './laz-pool.ts';

const encoders = new Map<string, LazEncoder>();

serveTasks<LazTask, { chunk: Uint8Array }>((t) => {
  const key = `${t.pointFormat}/${t.recordLength}/${t.chunkSize}`;
  let e = encoders.get(key);
  if (!e) encoders.set(key, (e = new LazEncoder(t.pointFormat, t.recordLength, { chunkSize: t.chunkSize })));
  return { chunk: e.compressChunk(t.records, t.count) };
}, { transfer: (r) => [r.chunk.buffer as ArrayBuffer] });
