import v8 from 'node:v8';
import vm from 'node:vm';
import { parentPort } from 'node:worker_threads';
import { runTask, type BuildTask } from './chunk.ts';

// A task leaves tens of MB of typed-array garbage that V8 collects late; collecting after each
// task keeps the worker's memory at one task's worth (the ingest's --memory budget counts on it).
v8.setFlagsFromString('--expose-gc');
const gc = vm.runInNewContext('gc') as () => void;

// One task at a time; payloads go back as transferables.
parentPort!.on('message', async (msg: { id: number; task: BuildTask }) => {
  try {
    const r = await runTask(msg.task);
    const transfer = 'nodes' in r ? r.nodes.map((n) => n.payload.buffer as ArrayBuffer) : [];
    parentPort!.postMessage({ id: msg.id, result: r }, transfer);
  } catch (e) {
    // The message is what users see (a bad file's name, field and problem); the stack only for debugging.
    parentPort!.postMessage({ id: msg.id, error: (e as Error).message ?? String(e), stack: (e as Error).stack });
  }
  if (!process.env.VANTAGE_NO_GC) gc();
});
