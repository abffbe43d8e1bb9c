/** A small pool of loader workers; requests beyond the pool's capacity wait in the caller's priority queue. */
import type { LoadRequest, LoadResult } from './worker.ts';

export class WorkerPool {
  private workers: { w: Worker; busy: number }[] = [];
  private pending = new Map<number, (r: LoadResult) => void>();
  private nextId = 1;
  readonly perWorker = 2;

  constructor(size: number) {
    for (let i = 0; i < size; i++) {
      const w = new Worker(new URL('./worker.ts', import.meta.url), { type: 'module', name: `vantage-loader-${i}` });
      const slot = { w, busy: 0 };
      w.onmessage = (e: MessageEvent<LoadResult>) => {
        slot.busy--;
        const cb = this.pending.get(e.data.id);
        this.pending.delete(e.data.id);
        cb?.(e.data);
      };
      this.workers.push(slot);
    }
  }

  get capacity(): number { return this.workers.length * this.perWorker; }
  get inFlight(): number { return this.pending.size; }
  get hasRoom(): boolean { return this.inFlight < this.capacity; }

  load(req: Omit<LoadRequest, 'id'>): Promise<LoadResult> {
    const id = this.nextId++;
    const slot = this.workers.reduce((a, b) => (b.busy < a.busy ? b : a));
    slot.busy++;
    return new Promise((resolve) => {
      this.pending.set(id, resolve);
      slot.w.postMessage({ ...req, id });
    });
  }

  dispose(): void { for (const s of this.workers) s.w.terminate(); }
}
