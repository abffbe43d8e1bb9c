/**
 * The ingest's tasks on other hosts (cluster mode): the worker's side (`vantage worker`). A task arrives with
 * paths relative to its ingest's prefix in object storage (remote.ts); its input files are downloaded into a
 * folder of this task, it runs in this process's worker threads with the same `runTask` as a local ingest
 * (the main thread stays free to renew the queue's lock), its output files are uploaded under the same
 * relative paths, and its result goes back as keys. The input LAS/LAZ files, read by every distribution part
 * of their ingest, are kept (by key) for the next parts in a cache folder; the caches of older ingests go.
 *
 * Re-running a task (a retry, or a task taken over from a killed worker) writes the same objects again: the
 * outputs are a function of the task alone, which is what keeps the nodes the same whoever ran what.
 */
import fs from 'node:fs';
import path from 'node:path';
import v8 from 'node:v8';
import type { BlobStore } from '@vantage/storage';
import type { WorkerPool } from '@vantage/workers';
import type { DistributeResult } from './distribute.ts';
import { keyOf, type RemoteReply, type RemoteTask } from './remote.ts';
import type { BuildTask, ChunkResult } from './tasks.ts';

export interface IngestWorkerOptions {
  blobs: BlobStore;
  /** This worker's local folder for task folders and the input cache (removed by `close`). */
  dir: string;
  pool: WorkerPool<BuildTask, unknown>;
  /** Ingests whose input files stay cached (the most recent ones). */
  keepInputs?: number;
}

const CHECK_REL = /^(?!\/)(?!.*(^|\/)\.\.?(\/|$))[^\\\0]+$/;

/** A relative path from a task: never absolute, never `..` (it becomes a path under our folder). */
function checked(rel: string): string {
  if (typeof rel !== 'string' || !CHECK_REL.test(rel)) throw new Error(`ingest task: bad relative path "${String(rel)}"`);
  return rel;
}

export class IngestWorker {
  private readonly cacheDir: string;
  private readonly downloads = new Map<string, Promise<string>>();
  /** Prefixes in the order their ingests were last seen (the input cache keeps the last few). */
  private readonly recent: string[] = [];
  private seq = 0;

  constructor(private readonly o: IngestWorkerOptions) {
    this.cacheDir = path.join(o.dir, 'inputs');
    fs.mkdirSync(this.cacheDir, { recursive: true });
  }

  /** An input file of the ingest, downloaded once per worker (by key). */
  private input(prefix: string, rel: string): Promise<string> {
    const key = keyOf(prefix, rel);
    let d = this.downloads.get(key);
    if (!d) {
      const file = path.join(this.cacheDir, ...key.split('/'));
      d = this.o.blobs.getFile(key, file).then(() => file);
      this.downloads.set(key, d);
      d.catch(() => this.downloads.delete(key));
    }
    return d;
  }

  private seen(prefix: string): void {
    const i = this.recent.indexOf(prefix);
    if (i >= 0) this.recent.splice(i, 1);
    this.recent.push(prefix);
    while (this.recent.length > (this.o.keepInputs ?? 2)) {
      const old = this.recent.shift()!;
      for (const k of [...this.downloads.keys()]) if (k.startsWith(`${old}/`)) this.downloads.delete(k);
      fs.rmSync(path.join(this.cacheDir, ...old.split('/')), { recursive: true, force: true });
    }
  }

  async run(payload: RemoteTask): Promise<RemoteReply> {
    const { prefix, task } = payload;
    if (typeof prefix !== 'string' || !/^tmp\/ingest\/[^/]+$/.test(prefix) || !task || typeof task !== 'object') throw new Error('ingest task: not a task of an ingest (prefix/task missing)');
    this.seen(prefix);
    const here = path.join(this.o.dir, `task-${process.pid}-${++this.seq}`);
    fs.mkdirSync(here, { recursive: true });
    const local = (rel: string): string => path.join(here, ...checked(rel).split('/'));
    const relOf = (p: string): string => path.relative(here, p).split(path.sep).join('/');
    const download = async (files: { path: string; count: number }[]): Promise<{ path: string; count: number }[]> => {
      const out = files.map((f) => ({ path: local(f.path), count: f.count }));
      await eightAtATime(files.map((f, i) => () => this.o.blobs.getFile(keyOf(prefix, f.path), out[i].path)));
      return out;
    };
    try {
      const t: BuildTask = task;
      if (t.kind === 'distribute') {
        const file = 'scene' in t.part ? t.file : await this.input(prefix, checked(t.file));
        const dir = local(t.dir);
        const r = (await this.o.pool.run({ ...t, file, dir })) as DistributeResult;
        await this.uploadTree(prefix, here, dir);
        for (const c of r.cells) for (const f of c.files) f.path = relOf(f.path);
        if (r.outside) r.outside.path = relOf(r.outside.path);
        return { result: v8.serialize(r).toString('base64') };
      }
      const rootPath = local(t.rootPath);
      fs.mkdirSync(path.dirname(rootPath), { recursive: true });
      const run = t.kind === 'chunk'
        ? { ...t, files: await download(t.files), rootPath }
        : { ...t, inputs: await download(t.inputs), rootPath };
      const r = (await this.o.pool.run(run)) as ChunkResult;
      if (fs.existsSync(rootPath)) await this.o.blobs.putFile(keyOf(prefix, t.rootPath), rootPath);
      // A chunk's payloads are MBs: an object of their own, named after the task's root file (unique per task).
      const nodesKey = keyOf(prefix, `nodes/${path.posix.basename(t.rootPath)}`);
      await this.o.blobs.put(nodesKey, v8.serialize(r.nodes));
      const nodeCount = r.nodes.length;
      return { result: v8.serialize({ ...r, nodes: [], rootPath: t.rootPath }).toString('base64'), nodesKey, nodeCount };
    } finally {
      fs.rmSync(here, { recursive: true, force: true });
    }
  }

  /** Every file under `dir` uploaded under its path relative to the task folder. */
  private async uploadTree(prefix: string, here: string, dir: string): Promise<void> {
    if (!fs.existsSync(dir)) return;
    const files = (fs.readdirSync(dir, { recursive: true, withFileTypes: true }) as fs.Dirent[])
      .filter((d) => d.isFile()).map((d) => path.join(d.parentPath ?? (d as unknown as { path: string }).path, d.name));
    await eightAtATime(files.map((f) => () => this.o.blobs.putFile(keyOf(prefix, path.relative(here, f)), f)));
  }

  close(): void {
    fs.rmSync(this.o.dir, { recursive: true, force: true });
  }
}

/**
 * Runs transfers eight at a time: a distribution part writes a spill file per cell (hundreds), and a chunk may
 * read one per part; all at once would open that many connections to the storage.
 */
async function eightAtATime(jobs: (() => Promise<void>)[]): Promise<void> {
  let next = 0;
  const one = async (): Promise<void> => {
    while (next < jobs.length) await jobs[next++]();
  };
  await Promise.all(Array.from({ length: Math.min(8, jobs.length) }, one));
}
