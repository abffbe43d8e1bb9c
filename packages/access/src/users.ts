/** Users, login sessions, API tokens and the login rate limit. */
import { isUniqueViolation, lockingTransaction, type AccessDb } from './db.ts';
import type { Sql } from '@vantage/sql';
import { HttpError } from './errors.ts';
import type { UserInfo } from './principal.ts';
import { dummyHash, hashPassword, newId, newSecret, sha256, verifyPassword } from './secrets.ts';

export const USERNAME_RE = /^[A-Za-z0-9][A-Za-z0-9._-]{1,63}$/;
const SESSION_MS = 7 * 24 * 3600 * 1000;
const now = () => Date.now();
const iso = () => new Date().toISOString();

interface UserRow { id: string; username: string; display_name: string; password_hash: string; role: 'user' | 'admin'; disabled: number; created: string }
const info = (r: UserRow): UserInfo => ({ id: r.id, username: r.username, displayName: r.display_name, role: r.role });

export function checkPassword(password: string): void {
  if (typeof password !== 'string' || password.length < 10) throw new HttpError(400, 'bad_request', 'a password has at least 10 characters');
  if (password.length > 256) throw new HttpError(400, 'bad_request', 'a password has at most 256 characters');
}

export class Users {
  constructor(private readonly db: AccessDb) {}

  async create(o: { username: string; password: string; displayName?: string; role?: 'user' | 'admin' }): Promise<UserInfo> {
    if (!USERNAME_RE.test(o.username)) throw new HttpError(400, 'bad_request', 'a username is 2-64 letters, digits, ".", "_" or "-", starting with a letter or digit');
    checkPassword(o.password);
    if (await this.byName(o.username)) throw new HttpError(409, 'conflict', `user "${o.username}" exists`);
    const hash = await hashPassword(o.password);
    const id = newId('u');
    try {
      await this.db.run('INSERT INTO users (id, username, display_name, password_hash, role, created, updated) VALUES (?, ?, ?, ?, ?, ?, ?)',
        [id, o.username, (o.displayName ?? o.username).slice(0, 200), hash, o.role ?? 'user', iso(), iso()]);
    } catch (e) {
      if (isUniqueViolation(e)) throw new HttpError(409, 'conflict', `user "${o.username}" exists`);
      throw e;
    }
    return (await this.get(id))!;
  }

  async get(id: string, q: Sql = this.db): Promise<UserInfo | undefined> {
    const r = await q.get<UserRow>('SELECT * FROM users WHERE id = ? AND disabled = 0', [id]);
    return r && info(r);
  }

  async byName(username: string): Promise<UserInfo | undefined> {
    const r = await this.db.get<UserRow>('SELECT * FROM users WHERE username = ? AND disabled = 0', [username]);
    return r && info(r);
  }

  async list(): Promise<UserInfo[]> {
    return (await this.db.all<UserRow>('SELECT * FROM users WHERE disabled = 0 ORDER BY username')).map(info);
  }

  async count(): Promise<number> {
    return Number((await this.db.get<{ n: number }>('SELECT count(*) AS n FROM users'))!.n);
  }

  /** The user when the password is right (constant work whether or not the user exists). */
  async authenticate(username: string, password: string): Promise<UserInfo | null> {
    const r = typeof username === 'string' && USERNAME_RE.test(username)
      ? await this.db.get<UserRow>('SELECT * FROM users WHERE username = ? AND disabled = 0', [username])
      : undefined;
    const ok = await verifyPassword(String(password ?? ''), r?.password_hash ?? await dummyHash());
    return r && ok ? info(r) : null;
  }

  /**
   * A new password ends every session and API token of the user (a thief's copy of either must not outlive
   * the change), except the one credential `keep` names: the session or token that made the change.
   */
  async setPassword(id: string, password: string, keep: { session?: string; token?: string } = {}): Promise<void> {
    checkPassword(password);
    const hash = await hashPassword(password);
    const keepSession = keep.session ? sha256(keep.session) : '', keepToken = keep.token ? sha256(keep.token) : '';
    await this.db.transaction(async (tx) => {
      await tx.run('UPDATE users SET password_hash = ?, updated = ? WHERE id = ?', [hash, iso(), id]);
      await tx.run('DELETE FROM sessions WHERE user_id = ? AND id_hash <> ?', [id, keepSession]);
      await tx.run('DELETE FROM api_tokens WHERE user_id = ? AND token_hash <> ?', [id, keepToken]);
    });
  }

  async setRole(id: string, role: 'user' | 'admin'): Promise<void> {
    await this.db.run('UPDATE users SET role = ?, updated = ? WHERE id = ?', [role, iso(), id]);
  }

  /** Disabling keeps the user's data (ownership, elements) but ends every session and token. */
  async disable(id: string): Promise<void> {
    await this.db.transaction(async (tx) => {
      await tx.run('UPDATE users SET disabled = 1, updated = ? WHERE id = ?', [iso(), id]);
      await tx.run('DELETE FROM sessions WHERE user_id = ?', [id]);
      await tx.run('DELETE FROM api_tokens WHERE user_id = ?', [id]);
    });
  }

  // --- sessions

  async createSession(userId: string): Promise<{ token: string; csrf: string; expires: number }> {
    const token = newSecret('vs'), csrf = newSecret('vc');
    const t = now();
    await this.db.run('INSERT INTO sessions (id_hash, user_id, csrf_token, created, expires, last_seen) VALUES (?, ?, ?, ?, ?, ?)',
      [sha256(token), userId, csrf, t, t + SESSION_MS, t]);
    await this.db.run('DELETE FROM sessions WHERE expires < ?', [t]);
    return { token, csrf, expires: t + SESSION_MS };
  }

  async session(token: string): Promise<{ user: UserInfo; csrf: string } | null> {
    if (!token.startsWith('vs_')) return null;
    const r = await this.db.get<UserRow & { csrf_token: string; expires: number }>(`SELECT s.csrf_token, s.expires, u.* FROM sessions s JOIN users u ON u.id = s.user_id
      WHERE s.id_hash = ? AND u.disabled = 0`, [sha256(token)]);
    if (!r || r.expires < now()) return null;
    return { user: info(r), csrf: r.csrf_token };
  }

  async endSession(token: string): Promise<void> {
    await this.db.run('DELETE FROM sessions WHERE id_hash = ?', [sha256(token)]);
  }

  // --- API tokens

  async createToken(userId: string, name: string, days?: number): Promise<{ id: string; token: string; name: string; expires: number | null }> {
    const token = newSecret('vt'), id = newId('t');
    const expires = days ? now() + days * 86400_000 : null;
    await this.db.run('INSERT INTO api_tokens (id, user_id, name, token_hash, created, expires) VALUES (?, ?, ?, ?, ?, ?)',
      [id, userId, name.slice(0, 100), sha256(token), iso(), expires]);
    return { id, token, name, expires };
  }

  async tokenUser(token: string): Promise<UserInfo | null> {
    if (!token.startsWith('vt_')) return null;
    const r = await this.db.get<UserRow & { token_id: string; expires: number | null; last_used: number | null }>(`SELECT t.id AS token_id, t.expires, t.last_used, u.* FROM api_tokens t JOIN users u ON u.id = t.user_id
      WHERE t.token_hash = ? AND u.disabled = 0`, [sha256(token)]);
    if (!r || (r.expires !== null && r.expires < now())) return null;
    // At most one write a minute per token: a (synchronous, fsynced) write per request would cost more than the request.
    if (r.last_used === null || r.last_used < now() - 60_000) await this.db.run('UPDATE api_tokens SET last_used = ? WHERE id = ?', [now(), r.token_id]);
    return info(r);
  }

  async tokens(userId: string): Promise<{ id: string; name: string; created: string; expires: number | null; lastUsed: number | null }[]> {
    return (await this.db.all<{ id: string; name: string; created: string; expires: number | null; last_used: number | null }>(
      'SELECT id, name, created, expires, last_used FROM api_tokens WHERE user_id = ? ORDER BY created', [userId]))
      .map((t) => ({ id: t.id, name: t.name, created: t.created, expires: t.expires, lastUsed: t.last_used }));
  }

  async revokeToken(userId: string, id: string): Promise<boolean> {
    return (await this.db.run('DELETE FROM api_tokens WHERE id = ? AND user_id = ?', [id, userId])).changes > 0;
  }
}

/** A reserved login attempt: `retryAfter` > 0 when it was refused (nothing reserved). */
export interface LoginAttempt {
  retryAfter: number;
  /** The password was right: the name's failures are forgotten and this attempt's reservations released. */
  succeeded(): Promise<void>;
}

/**
 * Login attempts per user name and per client address: after `perName` (`perAddress`) failures within
 * `windowMs`, further attempts are refused until the oldest leaves the window. Kept in the database, so
 * every server process on the database (several replicas in cluster mode) counts the same attempts. An
 * attempt is reserved — counted and recorded in one write transaction that first takes the 'logins' counter
 * row (the lock that orders reservations across processes on PostgreSQL; sqlite's writes are serial) —
 * before the slow password hash: parallel attempts cannot all read the count before any failure is written.
 * A row stays as a failure unless the login succeeds.
 */
export class LoginLimiter {
  constructor(private readonly db: AccessDb, private readonly perName = 5, private readonly perAddress = 50, private readonly windowMs = 15 * 60_000) {}

  reserve(username: string, address: string): Promise<LoginAttempt> {
    const name = `u:${username.toLowerCase()}`, addr = `a:${address}`;
    return lockingTransaction(this.db, async (tx): Promise<LoginAttempt> => {
      await tx.run("UPDATE counters SET value = value + 1 WHERE name = 'logins'");
      const t = now();
      await tx.run('DELETE FROM login_failures WHERE at < ?', [t - this.windowMs]);
      let wait = 0;
      for (const [key, max] of [[name, this.perName], [addr, this.perAddress]] as const) {
        const r = (await tx.get<{ n: number; first: number | null }>('SELECT count(*) AS n, min(at) AS first FROM login_failures WHERE key = ?', [key]))!;
        if (Number(r.n) >= max && r.first !== null) wait = Math.max(wait, 1, Math.ceil((Number(r.first) + this.windowMs - t) / 1000));
      }
      if (wait > 0) return { retryAfter: wait, succeeded: async () => {} };
      const attempt = newId('a');
      await tx.run('INSERT INTO login_failures (key, at, attempt) VALUES (?, ?, ?)', [name, t, attempt]);
      await tx.run('INSERT INTO login_failures (key, at, attempt) VALUES (?, ?, ?)', [addr, t, attempt]);
      return {
        retryAfter: 0,
        succeeded: () => this.db.transaction(async (tx2) => {
          await tx2.run('DELETE FROM login_failures WHERE key = ?', [name]);
          await tx2.run('DELETE FROM login_failures WHERE attempt = ?', [attempt]);
        }),
      };
    });
  }
}
