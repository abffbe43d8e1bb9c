/**
 * Pushes workspace changes to subscribers (the SSE streams). It polls the `changes` table, so writes made by
 * any process on the same database reach every client, in commit order, within one polling interval.
 */
import type { Workspaces } from './workspaces.ts';

/**
 * A change of a workspace. `ephemeral` ones (presence) are not stored: they carry seq 0, reach only the
 * streams open now, and are sent without an SSE id (they are not replayed on a resume).
 */
export interface Change { seq: number; workspaceId: string; event: Record<string, unknown>; ephemeral?: boolean }
type Listener = (c: Change) => void;

export class ChangeHub {
  private subs = new Map<string, Set<Listener>>();
  private seq: number;
  private timer: NodeJS.Timeout | null = null;

  constructor(private readonly ws: Workspaces, private readonly intervalMs = 100) {
    this.seq = ws.lastSeq();
  }

  subscribe(workspaceId: string, fn: Listener): () => void {
    let set = this.subs.get(workspaceId);
    if (!set) this.subs.set(workspaceId, (set = new Set()));
    set.add(fn);
    this.timer ??= setInterval(() => this.poll(), this.intervalMs);
    return () => {
      set!.delete(fn);
      if (!set!.size) this.subs.delete(workspaceId);
      if (!this.subs.size && this.timer) { clearInterval(this.timer); this.timer = null; }
    };
  }

  /** Deliver everything committed since the last poll (also called right after local writes). */
  poll(): void {
    for (;;) {
      const batch = this.ws.changesSince(this.seq);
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

  close(): void {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    this.subs.clear();
  }
}
