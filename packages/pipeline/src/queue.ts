/** A bounded FIFO between two nodes: a full queue makes `push` wait (backpressure), an empty one `pop`. */
export class BoundedQueue<T> {
  private items: T[] = [];
  private closed = false;
  private error: Error | null = null;
  private waitingPop: (() => void)[] = [];
  private waitingPush: (() => void)[] = [];
  /** Largest fill seen, for the progress view and tests. */
  highWater = 0;
  /** Total time producers spent blocked on a full queue (ms). */
  blockedMs = 0;

  constructor(readonly capacity: number) {
    if (!Number.isInteger(capacity) || capacity < 1) throw new RangeError(`queue capacity must be a positive integer, got ${capacity}`);
  }

  get size(): number {
    return this.items.length;
  }

  async push(item: T): Promise<void> {
    if (this.items.length >= this.capacity && !this.closed && !this.error) {
      const t0 = performance.now();
      while (this.items.length >= this.capacity && !this.closed && !this.error) {
        await new Promise<void>((r) => this.waitingPush.push(r));
      }
      this.blockedMs += performance.now() - t0;
    }
    if (this.error) throw this.error;
    if (this.closed) throw new Error('push on a closed queue');
    this.items.push(item);
    this.highWater = Math.max(this.highWater, this.items.length);
    this.wake(this.waitingPop);
  }

  /** Next item, or undefined once the queue is closed and drained. */
  async pop(): Promise<T | undefined> {
    while (this.items.length === 0) {
      if (this.error) throw this.error;
      if (this.closed) return undefined;
      await new Promise<void>((r) => this.waitingPop.push(r));
    }
    const item = this.items.shift()!;
    this.wake(this.waitingPush);
    return item;
  }

  /** No more items will come; consumers drain what is left. */
  close(): void {
    this.closed = true;
    this.wake(this.waitingPop, true);
    this.wake(this.waitingPush, true);
  }

  /** Abort both sides: pending and future push/pop reject with `e`. */
  fail(e: Error): void {
    this.error = e;
    this.items = [];
    this.wake(this.waitingPop, true);
    this.wake(this.waitingPush, true);
  }

  private wake(list: (() => void)[], all = false): void {
    if (all) for (const r of list.splice(0)) r();
    else list.shift()?.();
  }
}
