/**
 * Who else is in the workspace: their names and colours (chips), their cameras as small pyramids in their
 * colour (apex at the eye, base toward the target) and live through the change stream's `presence` events.
 * My camera goes out as a heartbeat while the workspace is open: at most once a second while it moves, every
 * 5 s while it does not (the server forgets me 15 s after the last one; leaving says so at once).
 */
import * as THREE from 'three';
import { authHeaders, type Vec3 } from '../api.ts';
import { api, session } from '../app/session.ts';
import { h } from '../app/dom.ts';
import type { AnnotationLayer } from '../annotations.ts';
import type { ToolHost } from './host.ts';

export interface PresenceUser { user: string; displayName: string; color: string; camera: { position: Vec3; target: Vec3; fov?: number }; seenAt: string }

const MIN_GAP_MS = 1000, IDLE_MS = 5000, FORGET_MS = 20_000;

export class PresenceView {
  readonly root = h('section', { className: 'vt-presence', id: 'presence' });
  readonly users = new Map<string, PresenceUser>();
  private readonly frusta = new Map<string, THREE.LineSegments>();
  private readonly group = new THREE.Group();
  /** My entry's key, as the server named it in its answer. */
  me: string | null = session.user?.id ?? null;
  private lastSent = 0;
  private pending = false;
  private timer = 0;
  private stopped = false;
  /** Heartbeats sent (the test hook). */
  sent = 0;

  constructor(private readonly host: ToolHost, private readonly workspaceId: string, layer: AnnotationLayer) {
    host.overlay.add(this.group);
    layer.onEvent((e) => { if (e.type === 'presence') this.onEvent(e as unknown as PresenceUser & { action: string }); });
    host.onCamera(() => this.beat(false));
    this.timer = window.setInterval(() => this.beat(true), 1000);
    window.addEventListener('pagehide', this.leave);
    void this.load();
    this.beat(true);
    this.render();
  }

  private url(): string { return `/api/workspaces/${encodeURIComponent(this.workspaceId)}/presence`; }

  private async load(): Promise<void> {
    try {
      const r = await api<{ users: PresenceUser[] }>(this.url());
      for (const u of r.users) if (u.user !== this.me) this.users.set(u.user, u);
      this.render();
    } catch { /* the stream's events still come */ }
  }

  /** Send my camera: on change at most once a second, else every 5 s. */
  private beat(idle: boolean): void {
    if (this.stopped) return;
    const now = Date.now();
    if (idle && now - this.lastSent < IDLE_MS && !this.pending) { this.expire(now); return; }
    if (now - this.lastSent < MIN_GAP_MS) { this.pending = true; return; }
    this.pending = false;
    this.lastSent = now;
    const c = this.host.getCamera();
    this.sent++;
    api<PresenceUser>(this.url(), { method: 'PUT', body: { camera: { position: c.position, target: c.target, fov: Math.min(179, Math.max(1, c.fov)) } } })
      .then((mine) => { if (this.me !== mine.user) { this.me = mine.user; this.users.delete(mine.user); this.render(); } })
      .catch(() => { /* offline for a moment: the next beat tries again */ });
  }

  /** Users not heard of for a while (a missed leave) go. */
  private expire(now: number): void {
    let gone = false;
    for (const [k, u] of this.users) if (now - Date.parse(u.seenAt) > FORGET_MS) { this.users.delete(k); gone = true; }
    if (gone) this.render();
  }

  private onEvent(e: PresenceUser & { action: string }): void {
    if (e.user === this.me) return;
    if (e.action === 'leave') this.users.delete(e.user);
    else this.users.set(e.user, { user: e.user, displayName: e.displayName, color: e.color, camera: e.camera, seenAt: e.seenAt });
    this.render();
  }

  private leave = (): void => {
    // keepalive: the request outlives the page.
    const headers: Record<string, string> = { ...authHeaders(), ...(session.csrf ? { 'X-CSRF-Token': session.csrf } : {}) };
    void fetch(this.url(), { method: 'DELETE', headers, keepalive: true, credentials: 'same-origin' }).catch(() => {});
  };

  stop(): void {
    this.stopped = true;
    clearInterval(this.timer);
    window.removeEventListener('pagehide', this.leave);
    this.leave();
    this.group.removeFromParent();
  }

  private render(): void {
    const chips = [...this.users.values()].map((u) => {
      const chip = h('li', { className: 'vt-chip', id: `presence-${u.user}`, dataset: { user: u.user } },
        h('i', { className: 'vt-dot', style: `background:${/^#[0-9a-f]{6}$/i.test(u.color) ? u.color : '#888'}` }),
        h('span', { textContent: u.displayName }));
      chip.title = `${u.displayName}: click to look from their camera`;
      chip.onclick = () => this.host.flyTo(u.camera.position, u.camera.target);
      return chip;
    });
    this.root.replaceChildren(h('h4', { textContent: chips.length ? `Here now (${chips.length})` : 'Nobody else here' }), h('ul', {}, ...chips));
    this.drawFrusta();
  }

  /** A pyramid per user: apex at their eye, a square base toward their target, sized to a tenth of the distance. */
  private drawFrusta(): void {
    for (const [k, f] of [...this.frusta]) {
      if (this.users.has(k)) continue;
      f.removeFromParent(); f.geometry.dispose(); (f.material as THREE.Material).dispose();
      this.frusta.delete(k);
    }
    for (const u of this.users.values()) {
      this.frusta.get(u.user)?.removeFromParent();
      const eye = this.host.toScene(u.camera.position), at = this.host.toScene(u.camera.target);
      const dir = at.clone().sub(eye);
      const dist = dir.length() || 1;
      dir.normalize();
      const d = Math.max(1, Math.min(dist * 0.1, 60));
      const half = d * Math.tan(THREE.MathUtils.degToRad(u.camera.fov ?? 60) / 2);
      const up = Math.abs(dir.z) > 0.99 ? new THREE.Vector3(0, 1, 0) : new THREE.Vector3(0, 0, 1);
      const right = new THREE.Vector3().crossVectors(dir, up).normalize().multiplyScalar(half);
      const top = new THREE.Vector3().crossVectors(right, dir).normalize().multiplyScalar(half);
      const c = eye.clone().addScaledVector(dir, d);
      const k = [c.clone().add(right).add(top), c.clone().sub(right).add(top), c.clone().sub(right).sub(top), c.clone().add(right).sub(top)];
      const pts: THREE.Vector3[] = [];
      for (let i = 0; i < 4; i++) pts.push(eye, k[i], k[i], k[(i + 1) % 4]);
      const f = new THREE.LineSegments(new THREE.BufferGeometry().setFromPoints(pts), new THREE.LineBasicMaterial({ color: new THREE.Color(u.color), depthTest: false, transparent: true }));
      f.name = `frustum:${u.user}`;
      this.frusta.set(u.user, f);
      this.group.add(f);
    }
    this.host.invalidate();
  }

  /** The frusta drawn (the test hook): user → apex in the workspace frame. */
  drawn(): { user: string; apex: Vec3; color: string }[] {
    return [...this.frusta.entries()].map(([user, f]) => {
      const a = new THREE.Vector3().fromBufferAttribute(f.geometry.getAttribute('position') as THREE.BufferAttribute, 0);
      return { user, apex: this.host.fromScene(a), color: `#${(f.material as THREE.LineBasicMaterial).color.getHexString()}` };
    });
  }
}
