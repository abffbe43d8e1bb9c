/**
 * The ingest's tasks on other hosts (cluster mode): the coordinator's side. A task (tasks.ts) names local
 * files under the ingest's work folder; here every such path becomes a path relative to that folder, which
 * is also the object key under the ingest's prefix in object storage (`tmp/ingest/<build>/<relative path>`),
 * and the task goes to the work queue. A worker (remote-worker.ts) downloads the task's input files, runs it
 * with the same `runTask` as a local ingest, uploads its output files under the same relative paths and puts
 * the task's result (with a chunk's encoded nodes, which are large) in an object; the queue carries only keys.
 *
 * The coordinator's own steps that read spill files (splitting cells that are too big, re-keying records
 * outside the cube) first fetch those files into the same place in its work folder (`fetch`); files it writes
 * itself are uploaded when a task first needs them. Everything under the prefix is deleted at the end.
 */
import { setMaxListeners } from 'node:events';
import fs from 'node:fs';
import path from 'node:path';
import v8 from 'node:v8';
import type { BlobStore } from '@vantage/storage';
import type { DistributeResult, DistributeTask } from './distribute.ts';
import type { BuildTask, ChunkResult, ChunkTask, EncodedNode, MergeTask, TaskResult } from './tasks.ts';

/** The part of @vantage/queue's TaskQueue the ingest uses (lod does not depend on BullMQ). */
export interface TaskSubmitter {
  run<R>(kind: string, payload: unknown, opts?: { attempts?: number; backoffMs?: number; label?: string; signal?: AbortSignal }): Promise<R>;
}

/** An ingest in cluster mode: where its tasks go and where their files are staged. */
export interface ClusterIngest {
  queue: TaskSubmitter;
  /** Object storage shared with the workers (the store's storage backend). */
  blobs: BlobStore;
}

/** The queue's task kind of ingest tasks (what `vantage worker` handles). */
export const INGEST_TASK = 'lod.ingest';

/** A task as it travels: paths relative to the ingest's prefix. */
export interface RemoteTask {
  prefix: string;
  task: BuildTask;
}

/** What a worker answers: the result (paths relative) serialised, and the object holding a chunk's nodes. */
export interface RemoteReply {
  /** v8.serialize of the result without node payloads, base64 (keeps NaN/Infinity ranges exact, unlike JSON). */
  result: string;
  /** Object (full key) of the encoded nodes: v8.serialize(EncodedNode[]). */
  nodesKey?: string;
  nodeCount?: number;
}

/** A chunk's or merge's result as the coordinator holds it: no nodes in memory, their object's key instead. */
export type RemoteChunkResult = ChunkResult & { nodesKey?: string };

/** The tmp prefix of an ingest, whose objects go when it ends. */
export const ingestPrefix = (build: string): string => `tmp/ingest/${build}`;

/** Storage keys by relative path: the one mapping both sides use. */
export const keyOf = (prefix: string, rel: string): string => `${prefix}/${rel.split(path.sep).join('/')}`;

export class RemoteTasks {
  readonly prefix: string;
  /** Relative paths whose objects exist (uploaded here or written by a worker). */
  private readonly stored = new Set<string>();
  private readonly uploads = new Map<string, Promise<void>>();
  private readonly inputs = new Map<string, string>();
  /** Tasks sent and not settled; `cleanup` cancels the queued ones and waits for the running ones. */
  private readonly inflight = new Set<Promise<unknown>>();
  private readonly stop = new AbortController();

  constructor(private readonly cluster: ClusterIngest, private readonly work: string, build: string, private readonly label: string) {
    this.prefix = ingestPrefix(build);
    // One listener per task in flight (hundreds at once): not a leak.
    setMaxListeners(Infinity, this.stop.signal);
  }

  private rel(p: string): string {
    const r = path.relative(this.work, p);
    if (!r || r.startsWith('..') || path.isAbsolute(r)) throw new Error(`internal: ${p} is outside the ingest's work folder ${this.work}`);
    return r.split(path.sep).join('/');
  }

  private abs(rel: string): string {
    return path.join(this.work, ...rel.split('/'));
  }

  /** Uploads a local file once (concurrent callers share the upload). */
  private upload(rel: string, file: string): Promise<void> {
    if (this.stored.has(rel)) return Promise.resolve();
    let u = this.uploads.get(rel);
    if (!u) {
      u = this.cluster.blobs.putFile(keyOf(this.prefix, rel), file).then(() => { this.stored.add(rel); });
      this.uploads.set(rel, u);
      u.catch(() => this.uploads.delete(rel));
    }
    return u;
  }

  /** An input LAS/LAZ file: uploaded once, under `input/<n>/<name>`. */
  private async input(file: string): Promise<string> {
    let rel = this.inputs.get(file);
    if (!rel) {
      rel = `input/${this.inputs.size}/${path.basename(file)}`;
      this.inputs.set(file, rel);
    }
    await this.upload(rel, file);
    return rel;
  }

  /** A work-folder file a task reads: the object a worker wrote, or the coordinator's own file uploaded now. */
  private async needed(p: string): Promise<string> {
    const rel = this.rel(p);
    if (!this.stored.has(rel)) await this.upload(rel, p);
    return rel;
  }

  private describe(t: BuildTask): string {
    if (t.kind === 'distribute') {
      const p = t.part;
      const range = 'points' in p ? `points ${p.points.join('-')}` : 'lazChunks' in p ? `LAZ chunks ${p.lazChunks.join('-')}` : `scene part ${p.scene}`;
      return `${this.label}: distribution of ${path.basename(t.file)} (${range})`;
    }
    return `${this.label}: ${t.kind} ${t.key}`;
  }

  async run<T extends BuildTask>(task: T): Promise<TaskResult<T>> {
    const t: BuildTask = task;
    let sent: BuildTask;
    if (t.kind === 'distribute') {
      // A generated scene's part is made where it is distributed: nothing to upload.
      const file = 'scene' in t.part ? t.file : await this.input(t.file);
      sent = { ...t, file, dir: this.rel(t.dir) } satisfies DistributeTask;
    } else if (t.kind === 'chunk') {
      const files = await Promise.all(t.files.map(async (f) => ({ path: await this.needed(f.path), count: f.count })));
      sent = { ...t, files, rootPath: this.rel(t.rootPath) } satisfies ChunkTask;
    } else {
      const inputs = await Promise.all(t.inputs.map(async (f) => ({ path: await this.needed(f.path), count: f.count })));
      sent = { ...t, inputs, rootPath: this.rel(t.rootPath) } satisfies MergeTask;
    }
    if (this.stop.signal.aborted) throw new Error(`${this.label}: stopped`);
    const sending = this.cluster.queue.run<RemoteReply>(INGEST_TASK, { prefix: this.prefix, task: sent } satisfies RemoteTask, { label: this.describe(t), signal: this.stop.signal });
    this.inflight.add(sending);
    const reply = await sending.finally(() => this.inflight.delete(sending));
    const result = v8.deserialize(Buffer.from(reply.result, 'base64')) as DistributeResult | ChunkResult;
    if (t.kind === 'distribute') {
      const r = result as DistributeResult;
      for (const c of r.cells) for (const f of c.files) { this.stored.add(f.path); f.path = this.abs(f.path); }
      if (r.outside) { this.stored.add(r.outside.path); r.outside.path = this.abs(r.outside.path); }
      return r as TaskResult<T>;
    }
    const r = result as RemoteChunkResult;
    if (r.rootCount > 0) this.stored.add(r.rootPath);
    r.rootPath = this.abs(r.rootPath);
    r.nodes = [];
    if (reply.nodesKey) r.nodesKey = reply.nodesKey;
    return r as TaskResult<T>;
  }

  /** The encoded nodes of a chunk or merge result (downloaded from the worker's object). */
  async nodes(r: RemoteChunkResult): Promise<EncodedNode[]> {
    if (!r.nodesKey) return r.nodes;
    return v8.deserialize(await this.cluster.blobs.get(r.nodesKey)) as EncodedNode[];
  }

  /** Work-folder files the coordinator reads itself, fetched from storage to their place (a few at a time). */
  async fetch(paths: string[]): Promise<void> {
    const todo = paths.filter((p) => !fs.existsSync(p));
    let next = 0;
    const one = async (): Promise<void> => {
      while (next < todo.length) {
        const p = todo[next++];
        fs.mkdirSync(path.dirname(p), { recursive: true });
        await this.cluster.blobs.getFile(keyOf(this.prefix, this.rel(p)), p);
      }
    };
    await Promise.all(Array.from({ length: 8 }, one));
  }

  /** Every object of the ingest deleted (at its end, whatever happened). */
  async cleanup(): Promise<void> {
    // A failed ingest may still have tasks queued or running: nothing of theirs may land after the deletion.
    this.stop.abort();
    await Promise.allSettled([...this.inflight, ...this.uploads.values()]);
    await this.cluster.blobs.deletePrefix(`${this.prefix}/`);
  }
}

/**
 * Hands results to `take` in the order of `keys` (sorted), whatever order they arrive in: each call gives
 * one result and resolves once every result that can be taken so far has been.
 */
export function inKeyOrder<R extends { key: string }>(keys: string[], take: (r: R) => Promise<void>): (r: R) => Promise<void> {
  const order = [...keys].sort();
  const ready = new Map<string, R>();
  let next = 0;
  let chain: Promise<void> = Promise.resolve();
  return (r) => {
    ready.set(r.key, r);
    chain = chain.then(async () => {
      while (next < order.length && ready.has(order[next])) {
        const x = ready.get(order[next])!;
        ready.delete(order[next++]);
        await take(x);
      }
    });
    return chain;
  };
}
