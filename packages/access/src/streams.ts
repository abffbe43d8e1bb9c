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
 *
 * Those checks read the database (async): what a stream writes goes through one promise chain per stream, so
 * its events keep their order whatever the checks' timing. A check whose reads began after a change reached
 * this process sees every commit before that change, a revocation included: changes that arrive during one
 * delivery share the next check instead of one check each (a burst of N changes costs a stream two checks,
 * not N). Ten editors on one workspace, each with a stream (tests/access.pg.test.ts -t "ten users", the
 * 2-core VM at load ~10): 38.7 s with a check per change, 13.7–17.4 s with shared checks (sqlite 12 s).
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
  resolve(req: IncomingMessage): Promise<Principal>;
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
  /** What the stream does next waits for what it does now (writes in order). */
  chain: Promise<void>;
  /** The latest check: when its reads began (performance.now()) and its outcome. */
  checked: { at: number; ok: Promise<boolean> } | null;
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
    const s: Stream = { req, res, opened, workspaceId, last: from, held: [], lastWrite: Date.now(), closed: false, chain: Promise.resolve(), checked: null, unsubscribe: () => {} };
    this.streams.add(s);
    s.unsubscribe = this.deps.hub.subscribe(workspaceId, (c) => {
      // Committed before now: a check that begins from now on sees what was committed before it.
      const at = performance.now();
      // Presence is about now: it does not wait for the replay (and has no place in the sequence).
      if (c.ephemeral) void this.then(s, () => this.deliverEphemeral(s, c.event, at));
      else if (s.held) s.held.push(c);
      else void this.then(s, () => this.deliver(s, [c], at));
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
  recheck(): Promise<void> {
    const at = performance.now();
    return Promise.all([...this.streams].map((s) => this.then(s, async () => { await this.check(s, at); }))).then(() => {});
  }

  /** End every stream, telling the clients why (e.g. the server stops). */
  closeAll(code: StreamEndCode = 'server_stopping'): void {
    for (const s of [...this.streams]) this.finish(s, end(code));
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
  }

  /** Run `step` after what the stream is doing; a failure (the database went away) cuts the stream. */
  private then(s: Stream, step: () => Promise<unknown>): Promise<void> {
    s.chain = s.chain.then(async () => {
      if (s.closed) return;
      try { await step(); } catch { this.drop(s); s.res.destroy(); } // no answer is better than a wrong one
    });
    return s.chain;
  }

  private async replay(s: Stream): Promise<void> {
    for (;;) {
      if (s.closed) return;
      let page: Awaited<ReturnType<Workspaces['changesSince']>>;
      const at = performance.now();
      try {
        page = await this.deps.workspaces.changesSince(s.last, s.workspaceId, this.pageSize);
      } catch {
        this.drop(s);
        s.res.destroy();
        return;
      }
      let ok = false;
      await this.then(s, async () => { ok = await this.deliver(s, page, at); });
      if (!ok) return;
      if (page.length < this.pageSize) break;
      // Let the client drain (and the server do other work) before the next page.
      if (s.res.writableNeedDrain) {
        await new Promise<void>((resolve) => { s.res.once('drain', resolve); s.res.once('close', resolve); });
      } else {
        await new Promise<void>((resolve) => setImmediate(resolve));
      }
    }
    // Caught up: what the hub delivered meanwhile follows (replayed ones are skipped by seq); the hub's later
    // deliveries queue behind it on the stream's chain.
    const held = s.held ?? [];
    s.held = null;
    const at = performance.now();
    void this.then(s, () => this.deliver(s, held, at));
  }

  /** Send the changes (known here at `at`) after the stream's position; false when the stream has ended. */
  private async deliver(s: Stream, changes: readonly { seq: number; event: Record<string, unknown> }[], at: number): Promise<boolean> {
    if (s.closed) return false;
    if (!changes.some((c) => c.seq > s.last)) return true;
    if (!(await this.check(s, at))) return false;
    const fresh = changes.filter((c) => c.seq > s.last);
    if (!fresh.length) return true;
    let out = '';
    for (const c of fresh) out += `id: ${c.seq}\nevent: ${String(c.event.type)}\ndata: ${JSON.stringify(c.event)}\n\n`;
    s.last = fresh[fresh.length - 1].seq;
    s.lastWrite = Date.now();
    s.res.write(out);
    return true;
  }

  /** An event that is not stored (presence): no SSE id, so a resume's position is not moved by it. */
  private async deliverEphemeral(s: Stream, event: Record<string, unknown>, at: number): Promise<void> {
    if (s.closed || !(await this.check(s, at))) return;
    s.res.write(`event: ${String(event.type)}\ndata: ${JSON.stringify(event)}\n\n`);
    s.lastWrite = Date.now();
  }

  /**
   * Whether the stream's credentials still give access as of `since` (a check whose reads began at or after
   * it is reused; otherwise one begins now); ends the stream (and returns false) when not.
   */
  private async check(s: Stream, since: number): Promise<boolean> {
    if (s.res.writableEnded || s.res.destroyed) this.drop(s); // ended by someone else (e.g. a stopping server)
    if (s.closed) return false;
    if (!s.checked || s.checked.at < since) {
      const at = performance.now();
      const ok = this.reason(s).then((why) => {
        if (why) this.finish(s, why);
        return !why;
      });
      s.checked = { at, ok };
      // A failed check is not reused: the next delivery asks again (this one cuts the stream through then()).
      ok.catch(() => { if (s.checked?.ok === ok) s.checked = null; });
    }
    const ok = await s.checked.ok;
    return ok && !s.closed;
  }

  private async reason(s: Stream): Promise<StreamEnd | null> {
    const was = s.opened;
    const now = await this.deps.resolve(s.req);
    if (was.user && now.user?.id !== was.user.id) {
      if (!(await this.deps.users.get(was.user.id))) return end('user_disabled');
      return end(was.via === 'session' ? 'session_ended' : 'token_revoked');
    }
    if (was.link && now.link?.id !== was.link.id) return end('link_revoked');
    if ((await this.deps.workspaces.level(now, s.workspaceId)) === 'none') return end('access_removed');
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
    const at = performance.now();
    for (const s of [...this.streams]) {
      void this.then(s, async () => {
        if (!(await this.check(s, at))) return;
        if (t - s.lastWrite >= KEEP_ALIVE_MS) { s.res.write(': keep-alive\n\n'); s.lastWrite = t; }
      });
    }
  }
}
