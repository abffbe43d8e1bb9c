/**
 * Who is in a workspace now: each viewer sends its camera as a heartbeat (PUT …/presence, at least every 5 s);
 * an entry not refreshed for `ttlMs` (15 s) is gone. Joins, camera updates and leaves go to the workspace's
 * change streams as `presence` events through the change hub (its one path to the streams), without a change
 * sequence number: presence is not stored, a reconnecting client asks GET …/presence for the current state.
 *
 * Kept in memory: heartbeats are many and short-lived, not worth a write each. With several server processes
 * (cluster mode) every heartbeat and leave also goes over pub-sub (Redis) to the others, and each process
 * keeps the same entries (seen at its own clock, so clocks need not agree) and expires them itself: a client
 * of any replica sees everyone, whichever replica their heartbeats reach. A process that starts late knows
 * everyone within one heartbeat interval (5 s).
 */
import { randomBytes } from 'node:crypto';
import type { ChangeHub, PubSub } from './hub.ts';

/** The channel of heartbeats and leaves between server processes. */
export const PRESENCE_CHANNEL = 'vantage:access:presence';
type Message = { origin: string; op: 'beat'; workspace: string; entry: PresenceEntry } | { origin: string; op: 'leave'; workspace: string; user: string };

export type PresenceCamera = { position: [number, number, number]; target: [number, number, number]; fov?: number };

export interface PresenceEntry {
  /** The user id, or `link-<id>` for a share-link guest without a login. */
  user: string;
  displayName: string;
  /** #rrggbb */
  color: string;
  camera: PresenceCamera;
  /** ISO time of the last heartbeat. */
  seenAt: string;
}

export type PresenceAction = 'join' | 'update' | 'leave';

/** Twelve colours that stay apart from each other on the dark background and from the ASPRS class colours. */
const PALETTE = ['#e6194b', '#3cb44b', '#ffe119', '#4363d8', '#f58231', '#911eb4', '#42d4f4', '#f032e6', '#bfef45', '#fabed4', '#469990', '#dcbeff'];

/** A user's colour: the same for the same id on every server and every day (FNV-1a of the id into the palette). */
export function colorOf(user: string): string {
  let h = 0x811c9dc5;
  for (let i = 0; i < user.length; i++) h = Math.imul(h ^ user.charCodeAt(i), 0x01000193) >>> 0;
  return PALETTE[h % PALETTE.length];
}

export class Presence {
  private entries = new Map<string, Map<string, { entry: PresenceEntry; seen: number }>>();
  private timer: NodeJS.Timeout | null = null;
  /** This process, on the bus: its own messages come back and are skipped. */
  private readonly origin = randomBytes(8).toString('hex');
  private unsubscribe: (() => Promise<void>) | null = null;

  /**
   * @param ttlMs how long an entry lives without a heartbeat
   * @param now the clock (tests move it)
   * @param bus pub-sub between server processes (cluster mode); none: this process only
   */
  constructor(private readonly hub: ChangeHub, readonly ttlMs = 15_000, private readonly now: () => number = Date.now, private readonly bus: PubSub | null = null) {}

  /** With a bus: take the other processes' heartbeats and leaves. */
  async start(): Promise<void> {
    if (!this.bus || this.unsubscribe) return;
    this.unsubscribe = await this.bus.subscribe(PRESENCE_CHANNEL, (m) => this.receive(m));
  }

  /** Record a heartbeat; the first one of a user in a workspace is a join, the next ones updates. */
  beat(workspaceId: string, user: string, displayName: string, camera: PresenceCamera, color?: string): PresenceEntry {
    const had = this.entries.get(workspaceId)?.get(user);
    const entry: PresenceEntry = { user, displayName, color: color ?? had?.entry.color ?? colorOf(user), camera, seenAt: new Date(this.now()).toISOString() };
    this.apply(workspaceId, entry);
    this.send({ origin: this.origin, op: 'beat', workspace: workspaceId, entry });
    return entry;
  }

  /** The user left (closed the workspace): gone at once rather than after the expiry. */
  leave(workspaceId: string, user: string): boolean {
    const had = this.applyLeave(workspaceId, user);
    // Told even when this process had no entry: the heartbeats may have gone to another replica.
    this.send({ origin: this.origin, op: 'leave', workspace: workspaceId, user });
    return had;
  }

  private apply(workspaceId: string, entry: PresenceEntry): void {
    this.sweep();
    let ws = this.entries.get(workspaceId);
    if (!ws) this.entries.set(workspaceId, (ws = new Map()));
    const had = ws.get(entry.user);
    ws.set(entry.user, { entry, seen: this.now() });
    this.emit(workspaceId, had ? 'update' : 'join', entry);
    this.timer ??= setInterval(() => this.sweep(), Math.min(1000, this.ttlMs / 2));
    this.timer.unref();
  }

  private applyLeave(workspaceId: string, user: string): boolean {
    const e = this.entries.get(workspaceId)?.get(user);
    if (!e) return false;
    this.drop(workspaceId, user);
    this.emit(workspaceId, 'leave', e.entry);
    return true;
  }

  private send(m: Message): void {
    this.bus?.publish(PRESENCE_CHANNEL, JSON.stringify(m)).catch(() => { /* the next heartbeat tells them */ });
  }

  private receive(raw: string): void {
    let m: Message;
    try { m = JSON.parse(raw) as Message; } catch { return; }
    if (!m || m.origin === this.origin || typeof m.workspace !== 'string') return;
    if (m.op === 'beat' && m.entry && typeof m.entry.user === 'string') this.apply(m.workspace, m.entry);
    else if (m.op === 'leave' && typeof m.user === 'string') this.applyLeave(m.workspace, m.user);
  }

  /** Everyone in the workspace now, in order of arrival. */
  list(workspaceId: string): PresenceEntry[] {
    this.sweep();
    return [...(this.entries.get(workspaceId)?.values() ?? [])].map((e) => e.entry);
  }

  /** Drop the entries whose last heartbeat is older than the expiry, each with a leave event. */
  sweep(): void {
    const t = this.now();
    for (const [wid, ws] of [...this.entries]) {
      for (const [user, e] of [...ws]) {
        if (t - e.seen <= this.ttlMs) continue;
        this.drop(wid, user);
        this.emit(wid, 'leave', e.entry);
      }
    }
  }

  close(): void {
    if (this.timer) clearInterval(this.timer);
    this.timer = null;
    this.entries.clear();
    const u = this.unsubscribe;
    this.unsubscribe = null;
    void u?.().catch(() => {});
  }

  private drop(workspaceId: string, user: string): void {
    const ws = this.entries.get(workspaceId);
    ws?.delete(user);
    if (ws && !ws.size) this.entries.delete(workspaceId);
    if (!this.entries.size && this.timer) { clearInterval(this.timer); this.timer = null; }
  }

  private emit(workspaceId: string, action: PresenceAction, e: PresenceEntry): void {
    this.hub.broadcast(workspaceId, { type: 'presence', action, ...e });
  }
}
