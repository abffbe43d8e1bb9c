/**
 * Pushes workspace changes to subscribers (the SSE streams). The `changes` table is the feed: the hub reads
 * what was committed after its position, so writes made by any process on the same database reach every
 * client, in commit order. It reads when told (a write of this process, or a message on the pub-sub channel
 * from another server process: cluster mode, Redis) and on a timer while anyone listens: every 100 ms without
 * pub-sub, every second with it (then only a safety net for messages lost while Redis reconnected).
 */
import type { Workspaces } from './workspaces.ts';

/**
 * A change of a workspace. `ephemeral` ones (presence) are not stored: they carry seq 0, reach only the
 * streams open now, and are sent without an SSE id (they are not replayed on a resume).
 */
export interface Change { seq: number; workspaceId: string; event: Record<string, unknown>; ephemeral?: boolean }
type Listener = (c: Change) => void;

/** Publish / subscribe between server processes (`openPubSub` of @vantage/queue: Redis). */
export interface PubSub {
  publish(channel: string, message: string): Promise<void>;
  subscribe(channel: string, fn: (message: string) => void): Promise<() => Promise<void>>;
  close(): Promise<void>;
}

/** The channel on which a process says "the feed moved" (the message is the seq it wrote up to). */
export const CHANGES_CHANNEL = 'vantage:access:changes';

export class ChangeHub {
  private subs = new Map<string, Set<Listener>>();
  private seq = 0;
  private timer: NodeJS.Timeout | null = null;
  private started: Promise<void> | null = null;
  private running: Promise<void> | null = null;
  private again = false;
  private unsubscribeBus: (() => Promise<void>) | null = null;
  private closed = false;

  constructor(private readonly ws: Workspaces, private readonly bus: PubSub | null = null, private readonly intervalMs: number = bus ? 1000 : 100) {}

  /** Take the feed's current end as the position; with pub-sub, listen to the other processes' writes. */
  start(): Promise<void> {
    this.started ??= (async () => {
      this.seq = await this.ws.lastSeq();
      if (this.bus) this.unsubscribeBus = await this.bus.subscribe(CHANGES_CHANNEL, () => { void this.poll(); });
    })();
    return this.started;
  }

  subscribe(workspaceId: string, fn: Listener): () => void {
    let set = this.subs.get(workspaceId);
    if (!set) this.subs.set(workspaceId, (set = new Set()));
    set.add(fn);
    this.timer ??= setInterval(() => { void this.poll(); }, this.intervalMs);
    return () => {
      set!.delete(fn);
      if (!set!.size) this.subs.delete(workspaceId);
      if (!this.subs.size && this.timer) { clearInterval(this.timer); this.timer = null; }
    };
  }

  /**
   * Deliver everything committed since the last read. Reads do not overlap: a call while one runs makes it
   * read once more, and resolves when that is done. Never rejects (a failed read is retried by the next call).
   */
  poll(): Promise<void> {
    if (this.running) { this.again = true; return this.running; }
    this.running = (async () => {
      do {
        this.again = false;
        try { await this.drain(); } catch { /* the database went away (closing): the next poll tries again */ }
      } while (this.again && !this.closed);
    })().finally(() => { this.running = null; });
    return this.running;
  }

  /**
   * After a write of this process: deliver it here now, and tell the other processes. The message is not
   * waited for: with Redis away, ioredis retries a publish for seconds, and the write's answer must not wait
   * (the other processes' timer catches up).
   */
  async changed(): Promise<void> {
    await this.poll();
    this.bus?.publish(CHANGES_CHANNEL, String(this.seq)).catch(() => { /* their timer catches up */ });
  }

  private async drain(): Promise<void> {
    await this.start();
    for (;;) {
      if (this.closed) return;
      const batch = await this.ws.changesSince(this.seq);
      if (!batch.length) return;
      for (const c of batch) {
        this.seq = c.seq;
        for (const fn of this.subs.get(c.workspaceId) ?? []) {
          try { fn(c); } catch { /* a broken stream must not stop the others */ }
        }
      }
      if (batch.length < 1000) return;
    }
  }

  /** Tell the workspace's subscribers of an event that is not stored (presence), at once. */
  broadcast(workspaceId: string, event: Record<string, unknown>): void {
    const c: Change = { seq: 0, workspaceId, event, ephemeral: true };
    for (const fn of this.subs.get(workspaceId) ?? []) {
      try { fn(c); } catch { /* a broken stream must not stop the others */ }
    }
  }

  async close(): Promise<void> {
    this.closed = true;
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    this.subs.clear();
    const u = this.unsubscribeBus;
    this.unsubscribeBus = null;
    await u?.().catch(() => {});
  }
}
