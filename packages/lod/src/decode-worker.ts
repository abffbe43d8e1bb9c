import { parentPort } from 'node:worker_threads';
import { openPointFile } from '@vantage/las';

/**
 * Decodes a range of LAZ chunks and streams the raw records back. At most `window`
 * batches are in flight: the worker waits for the main thread's acks (backpressure).
 */
const port = parentPort!;
let credits = 0;
let wake: (() => void) | undefined;

port.on('message', (msg: { type: 'ack' } | { type: 'decode'; file: string; range: [number, number]; window: number }) => {
  if (msg.type === 'ack') {
    credits++;
    wake?.();
    return;
  }
  credits = msg.window;
  void decode(msg.file, msg.range).then(
    () => port.postMessage({ type: 'done' }),
    (e: Error) => port.postMessage({ type: 'error', error: e.message }),
  );
});

async function decode(file: string, range: [number, number]): Promise<void> {
  const r = await openPointFile(file);
  try {
    for await (const b of r.records({ lazChunkRange: range })) {
      while (credits <= 0) await new Promise<void>((res) => { wake = res; });
      credits--;
      port.postMessage({ type: 'batch', count: b.count, data: b.data }, [b.data.buffer as ArrayBuffer]);
    }
  } finally {
    await r.close();
  }
}
