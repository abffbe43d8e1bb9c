/**
 * LAZ compression off the calling thread: a server streaming a LAZ export would otherwise stop answering for
 * each chunk it compresses (~0.1-0.2 s per 50,000 points on this machine). Threads start on first use and do
 * not keep the process alive; a pool serves every export of its process, tasks queue.
 */
import os from 'node:os';
import { WorkerPool } from '@vantage/workers';
import type { WriterOptions } from '@vantage/las';

export interface LazTask { pointFormat: number; recordLength: number; chunkSize: number; records: Uint8Array; count: number }

export class LazCompressPool {
  private pool: WorkerPool<LazTask, { chunk: Uint8Array }> | undefined;

  /** Default: one thread less than the cores, 1 to 2. */
  constructor(readonly size = Math.max(1, Math.min(2, os.availableParallelism() - 1))) {}

  /** A `compressChunk` (WriterOptions / ExportOptions) for outputs of this layout. */
  compressor(pointFormat: number, recordLength: number, chunkSize: number): NonNullable<WriterOptions['compressChunk']> {
    return async (records, count) => {
      this.pool ??= new WorkerPool({ source: new URL('./laz-worker.ts', import.meta.url), size: this.size, name: 'laz', unref: true });
      const r = await this.pool.run({ pointFormat, recordLength, chunkSize, records, count }, [records.buffer as ArrayBuffer]);
      return r.chunk;
    };
  }

  async close(): Promise<void> {
    const p = this.pool;
    this.pool = undefined;
    await p?.close();
  }
}
