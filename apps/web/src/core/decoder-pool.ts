/**
 * A small pool of loader workers (core/worker.ts) for node and layer payloads alike; node loads beyond the
 * pool's capacity wait in the core's load queue (core/loader.ts), which also bounds the layer loads.
 */
import type { LayerRequest, LayerResult, NodeRequest, NodeResult, PayloadLoader, PointRequest, PointResult, WorkerRequest, WorkerResult } from './protocol.ts';

export class DecoderPool implements PayloadLoader {
  private workers: { w: Worker; busy: number }[] = [];
  private pending = new Map<number, (r: WorkerResult) => void>();
  private nextId = 1;
  private nodesInFlight = 0;
  readonly perWorker = 2;

  constructor(size: number) {
    for (let i = 0; i < size; i++) {
      const w = new Worker(new URL('./worker.ts', import.meta.url), { type: 'module', name: `vantage-loader-${i}` });
      const slot = { w, busy: 0 };
      w.onmessage = (e: MessageEvent<WorkerResult>) => {
        slot.busy--;
        const cb = this.pending.get(e.data.id);
        this.pending.delete(e.data.id);
        cb?.(e.data);
      };
      this.workers.push(slot);
    }
  }

  get capacity(): number { return this.workers.length * this.perWorker; }
  /** Node loads in flight (what the stats overlay shows as loading). */
  get inFlight(): number { return this.nodesInFlight; }
  get hasRoom(): boolean { return this.nodesInFlight < this.capacity; }

  async loadNode(req: NodeRequest): Promise<NodeResult> {
    this.nodesInFlight++;
    try { return (await this.send({ ...req, kind: 'node' })) as NodeResult; } finally { this.nodesInFlight--; }
  }

  loadLayer(req: LayerRequest): Promise<LayerResult> { return this.send({ ...req, kind: 'layer' }) as Promise<LayerResult>; }

  /** One stored point (picking); not counted as a node load. */
  loadPoint(req: PointRequest): Promise<PointResult> { return this.send({ ...req, kind: 'point' }) as Promise<PointResult>; }

  private send(req: ({ kind: 'node' } & NodeRequest) | ({ kind: 'layer' } & LayerRequest) | ({ kind: 'point' } & PointRequest)): Promise<WorkerResult> {
    const id = this.nextId++;
    const slot = this.workers.reduce((a, b) => (b.busy < a.busy ? b : a));
    slot.busy++;
    return new Promise((resolve) => {
      this.pending.set(id, resolve);
      const msg: WorkerRequest = { ...req, id };
      slot.w.postMessage(msg);
    });
  }

  dispose(): void { for (const s of this.workers) s.w.terminate(); }
}
