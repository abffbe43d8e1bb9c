/**
 * The g-buffer gzip thread (encode.ts encodeGBufferAsync): pako at the asked level, off the server's event
 * loop (a 2048 × 1024 depth buffer takes about 0.7 s at level 6 on a busy core; meanwhile the server would
 * answer nothing).
 */
import pako from 'pako';
import { serveTasks } from '@vantage/workers';

serveTasks<{ bytes: Uint8Array; level: number }, Uint8Array>((t) => pako.gzip(t.bytes, { level: t.level as 6 }), {
  transfer: (r) => [r.buffer as ArrayBuffer],
});
