/**
 * Who is in a workspace now: each viewer sends its camera as a heartbeat (PUT …/presence, at least every 5 s);
 * an entry not refreshed for `ttlMs` (15 s) is gone. Joins, camera updates and leaves go to the workspace's
 * change streams as `presence` events through the change hub (its one path to the streams), without a change
 * sequence number: presence is not stored, a reconnecting client asks GET …/presence for the current state.
 *
 * Kept in this process's memory: right for one server. Several servers behind one database (cluster mode,
 * issue 17) need it in shared storage, like the changes table.
 */
import type { ChangeHub } from './hub.ts';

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

  /**
   * @param ttlMs how long an entry lives without a heartbeat
   * @param now the clock (tests move it)
   */
  constructor(private readonly hub: ChangeHub, readonly ttlMs = 15_000, private readonly now: () => number = Date.now) {}

  /** Record a heartbeat; the first one of a user in a workspace is a join, the next ones updates. */
  beat(workspaceId: string, user: string, displayName: string, camera: PresenceCamera, color?: string): PresenceEntry {
    this.sweep();
    let ws = this.entries.get(workspaceId);
    if (!ws) this.entries.set(workspaceId, (ws = new Map()));
    const t = this.now();
    const had = ws.get(user);
    const entry: PresenceEntry = { user, displayName, color: color ?? had?.entry.color ?? colorOf(user), camera, seenAt: new Date(t).toISOString() };
    ws.set(user, { entry, seen: t });
    this.emit(workspaceId, had ? 'update' : 'join', entry);
    this.timer ??= setInterval(() => this.sweep(), Math.min(1000, this.ttlMs / 2));
    this.timer.unref();
    return entry;
  }

  /** The user left (closed the workspace): gone at once rather than after the expiry. */
  leave(workspaceId: string, user: string): boolean {
    const e = this.entries.get(workspaceId)?.get(user);
    if (!e) return false;
    this.drop(workspaceId, user);
    this.emit(workspaceId, 'leave', e.entry);
    return true;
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
