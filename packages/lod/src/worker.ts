import v8 from 'node:v8';
import vm from 'node:vm';
import { serveTasks } from '@vantage/workers';
import { runTask } from './dispatch.ts';
import type { BuildTask } from './tasks.ts';

// A task leaves tens of MB of typed-array garbage that V8 collects late; collecting after each
// task keeps the worker's memory at one task's worth (the ingest's --memory budget counts on it).
v8.setFlagsFromString('--expose-gc');
const gc = vm.runInNewContext('gc') as () => void;

// One task at a time; payloads go back as transferables.
serveTasks((task: BuildTask) => runTask(task), {
  transfer: (r) => ('nodes' in r ? r.nodes.map((n) => n.payload.buffer as ArrayBuffer) : []),
  after: () => { if (!process.env.VANTAGE_NO_GC) gc(); },
});
