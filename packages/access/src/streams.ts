/**
 * Workspace change streams (`GET /api/workspaces/:id/events`, server-sent events).
 *
 * A stream first replays the changes after the client's position, page by page until it has caught up, then
 * follows the live changes of the hub. It subscribes to the hub before the first page is read and holds what
 * the hub delivers until the replay is done, so a change committed meanwhile (by this or another process) is
 * sent exactly once, in order: nothing falls between the replay and the live feed.
 *
 * The credentials the stream was opened with are checked again, from the request itself, before every
 * delivery (each live event, each replayed page) and every few seconds without events: a logged-out or
 * expired session, a revoked token, a disabled user, a revoked or expired share link, or lost workspace
 * access ends the stream with an `access.ended` event that says why.
 */
import type { IncomingMessage, ServerResponse } from 'node:http';
import type { Change, ChangeHub } from './hub.ts';
import type { Principal } from './principal.ts';
import type { Users } from './users.ts';
import type { Workspaces } from './workspaces.ts';

export type StreamEndCode = 'session_ended' | 'token_revoked' | 'user_disabled' | 'link_revoked' | 'access_removed' | 'server_stopping';
export interface StreamEnd { code: StreamEndCode; message: string }

const ENDS: Record<StreamEndCode, string> = {
  session_ended: 'the session ended (logged out, expired, or the password was changed elsewhere)',
  token_revoked: 'the API token was revoked or expired',
  user_disabled: 'the user was disabled',
  link_revoked: 'the share link was revoked or expired, or its creator can no longer share the workspace',
  access_removed: 'access to the workspace was removed',
  server_stopping: 'the server is stopping; reconnect later',
};
const end = (code: StreamEndCode): StreamEnd => ({ code, message: ENDS[code] });

/** What a stream needs of the access services. */
export interface StreamDeps {
  hub: ChangeHub;
  workspaces: Workspaces;
  users: Users;
  /** Who the request's credentials name now (not cached). */
  resolve(req: IncomingMessage): Principal;
}

interface Stream {
  req: IncomingMessage;
  res: ServerResponse;
  /** Who opened the stream: the credentials whose end ends it. */
  opened: Principal;
  workspaceId: string;
  /** The last change sent. */
  last: number;
  /** Changes the hub delivered while the replay was still running. */
  held: Change[] | null;
  lastWrite: number;
  closed: boolean;
  unsubscribe(): void;
}

const KEEP_ALIVE_MS = 15_000;

export class ChangeStreams {
  private streams = new Set<Stream>();
  private timer: NodeJS.Timeout | null = null;

  /**
   * @param checkMs how often every stream re-checks its credentials without events
   * @param pageSize changes per replayed page (the client's backpressure is honoured between pages)
   */
  constructor(private readonly deps: StreamDeps, readonly checkMs = 2_000, private readonly pageSize = 500) {}

  get size(): number {
    return this.streams.size;
  }

  /** Answer the request with the stream of the workspace's changes after `from` (rights already checked). */
  serve(req: IncomingMessage, res: ServerResponse, opened: Principal, workspaceId: string, from: number): void {
    res.writeHead(200, { 'Content-Type': 'text/event-stream; charset=utf-8', 'Cache-Control': 'no-store', Connection: 'keep-alive', 'X-Accel-Buffering': 'no' });
    res.write(`retry: 1000\n: stream of workspace ${workspaceId} from change ${from}\n\n`);
    const s: Stream = { req, res, opened, workspaceId, last: from, held: [], lastWrite: Date.now(), closed: false, unsubscribe: () => {} };
    this.streams.add(s);
    s.unsubscribe = this.deps.hub.subscribe(workspaceId, (c) => {
      // Presence is about now: it does not wait for the replay (and has no place in the sequence).
      if (c.ephemeral) this.deliverEphemeral(s, c.event);
      else if (s.held) s.held.push(c);
      else this.deliver(s, [c]);
    });
    if (!this.timer) {
      this.timer = setInterval(() => this.tick(), this.checkMs);
      this.timer.unref();
    }
    req.on('close', () => this.drop(s));
    res.on('close', () => this.drop(s));
    void this.replay(s);
  }

  /** Re-check every stream now (after a logout, a revocation, a disabled user… in this process). */
  recheck(): void {
    for (const s of [...this.streams]) this.check(s);
  }

  /** End every stream, telling the clients why (e.g. the server stops). */
  closeAll(code: StreamEndCode = 'server_stopping'): void {
    for (const s of [...this.streams]) this.finish(s, end(code));
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
  }

  private async replay(s: Stream): Promise<void> {
    for (;;) {
      if (s.closed) return;
      const page = this.deps.workspaces.changesSince(s.last, s.workspaceId, this.pageSize);
      if (!this.deliver(s, page)) return;
      if (page.length < this.pageSize) break;
      // Let the client drain (and the server do other work) before the next page.
      if (s.res.writableNeedDrain) {
        await new Promise<void>((resolve) => { s.res.once('drain', resolve); s.res.once('close', resolve); });
      } else {
        await new Promise<void>((resolve) => setImmediate(resolve));
      }
    }
    // Caught up, and no await since the last read: what the hub held follows (replayed ones are skipped by seq).
    const held = s.held ?? [];
    s.held = null;
    this.deliver(s, held);
  }

  /** Send the changes after the stream's position; false when the stream has ended. */
  private deliver(s: Stream, changes: readonly { seq: number; event: Record<string, unknown> }[]): boolean {
    if (s.closed) return false;
    const fresh = changes.filter((c) => c.seq > s.last);
    if (!fresh.length) return true;
    if (!this.check(s)) return false;
    let out = '';
    for (const c of fresh) out += `id: ${c.seq}\nevent: ${String(c.event.type)}\ndata: ${JSON.stringify(c.event)}\n\n`;
    s.last = fresh[fresh.length - 1].seq;
    s.lastWrite = Date.now();
    s.res.write(out);
    return true;
  }

  /** An event that is not stored (presence): no SSE id, so a resume's position is not moved by it. */
  private deliverEphemeral(s: Stream, event: Record<string, unknown>): void {
    if (s.closed || !this.check(s)) return;
    s.res.write(`event: ${String(event.type)}\ndata: ${JSON.stringify(event)}\n\n`);
    s.lastWrite = Date.now();
  }

  /** Whether the stream's credentials still give access; ends it (and returns false) when not. */
  private check(s: Stream): boolean {
    if (s.res.writableEnded || s.res.destroyed) this.drop(s); // ended by someone else (e.g. a stopping server)
    if (s.closed) return false;
    const why = this.reason(s);
    if (why) this.finish(s, why);
    return !why;
  }

  private reason(s: Stream): StreamEnd | null {
    const was = s.opened;
    const now = this.deps.resolve(s.req);
    if (was.user && now.user?.id !== was.user.id) {
      if (!this.deps.users.get(was.user.id)) return end('user_disabled');
      return end(was.via === 'session' ? 'session_ended' : 'token_revoked');
    }
    if (was.link && now.link?.id !== was.link.id) return end('link_revoked');
    if (this.deps.workspaces.level(now, s.workspaceId) === 'none') return end('access_removed');
    return null;
  }

  private finish(s: Stream, why: StreamEnd): void {
    if (s.closed) return;
    s.res.end(`event: access.ended\ndata: ${JSON.stringify({ type: 'access.ended', ...why })}\n\n`);
    this.drop(s);
  }

  private drop(s: Stream): void {
    if (s.closed) return;
    s.closed = true;
    s.unsubscribe();
    this.streams.delete(s);
    if (!this.streams.size && this.timer) { clearInterval(this.timer); this.timer = null; }
  }

  private tick(): void {
    const t = Date.now();
    for (const s of [...this.streams]) {
      try {
        if (!this.check(s)) continue;
        if (t - s.lastWrite >= KEEP_ALIVE_MS) { s.res.write(': keep-alive\n\n'); s.lastWrite = t; }
      } catch {
        s.res.destroy(); // the database went away under the stream: no answer is better than a wrong one
      }
    }
  }
}
