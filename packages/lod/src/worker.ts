import { parentPort } from 'node:worker_threads';
import { runTask, type BuildTask } from './chunk.ts';

// One task at a time; payloads go back as transferables.
parentPort!.on('message', (msg: { id: number; task: BuildTask }) => {
  try {
    const r = runTask(msg.task);
    const transfer = [r.rootRecords.buffer as ArrayBuffer, ...r.nodes.map((n) => n.payload.buffer as ArrayBuffer)];
    parentPort!.postMessage({ id: msg.id, result: r }, transfer);
  } catch (e) {
    parentPort!.postMessage({ id: msg.id, error: (e as Error).stack ?? String(e) });
  }
});
