/** `vantage user …`, `vantage token create`, `vantage access …`: users and dataset rights of a store (<store>/access.sqlite). */
import fs from 'node:fs';
import path from 'node:path';
import { DatasetRights, Users, openAccessDb, type AccessDb, type GrantLevel } from '@vantage/access/store';
import { Store } from '@vantage/store';

/**
 * The store's access database. `create`: made with the folder when missing (users may come before the first
 * ingest); otherwise a store without one has no users, and a lookup must not leave a database behind.
 */
function openDb(storeDir: string, create = true): AccessDb | null {
  if (fs.existsSync(storeDir) && !fs.statSync(storeDir).isDirectory()) throw new Error(`${storeDir} is not a folder`);
  const file = path.join(storeDir, 'access.sqlite');
  if (!create && !fs.existsSync(file)) return null;
  return openAccessDb(file);
}

/** Fails (before any work) when --owner names no user of the store. */
export function checkUser(storeDir: string, who: string): void {
  const db = openDb(storeDir, false);
  if (!db) throw new Error(`no user "${who}" (${storeDir} has no users yet)`);
  try {
    userId(new Users(db), who);
  } finally {
    db.close();
  }
}

async function readPassword(o: { passwordStdin?: boolean }): Promise<string> {
  if (process.env.VANTAGE_PASSWORD) return process.env.VANTAGE_PASSWORD;
  if (!o.passwordStdin) throw new Error('give the password on standard input with --password-stdin (or in VANTAGE_PASSWORD)');
  const chunks: Buffer[] = [];
  for await (const c of process.stdin) chunks.push(c as Buffer);
  return Buffer.concat(chunks).toString('utf8').replace(/\r?\n$/, '');
}

const print = (json: boolean | undefined, value: unknown, text: () => string) => process.stdout.write(`${json ? JSON.stringify(value, null, 2) : text()}\n`);

export async function userAdd(username: string, o: { store: string; admin?: boolean; displayName?: string; passwordStdin?: boolean; json?: boolean }): Promise<void> {
  const db = openDb(o.store)!;
  try {
    const password = await readPassword(o);
    const u = await new Users(db).create({ username, password, displayName: o.displayName, role: o.admin ? 'admin' : 'user' }).catch((e: Error) => { throw new Error(e.message); });
    print(o.json, u, () => `created ${u.role} ${u.username} (${u.id})`);
  } finally {
    db.close();
  }
}

export function userList(o: { store: string; json?: boolean }): void {
  const db = openDb(o.store, false);
  try {
    const list = db ? new Users(db).list() : [];
    print(o.json, { users: list }, () => (list.length ? list.map((u) => `${u.username.padEnd(24)} ${u.role.padEnd(6)} ${u.id}`).join('\n') : 'no users'));
  } finally {
    db?.close();
  }
}

export function tokenCreate(username: string, o: { store: string; name?: string; days?: number; json?: boolean }): void {
  const db = openDb(o.store, false);
  if (!db) throw new Error(`no user "${username}" (${o.store} has no users yet)`);
  try {
    const users = new Users(db);
    const u = users.byName(username);
    if (!u) throw new Error(`no user "${username}"`);
    const t = users.createToken(u.id, o.name ?? 'cli', o.days);
    print(o.json, t, () => `${t.token}\n(keep it secret: it is shown only now; use it as "Authorization: Bearer <token>")`);
  } finally {
    db.close();
  }
}

/** Resolve a user given by name or id. */
function userId(users: Users, who: string): string {
  const u = users.byName(who) ?? users.get(who);
  if (!u) throw new Error(`no user "${who}"`);
  return u.id;
}

export function accessCmd(datasetId: string, o: { store: string; public?: boolean; private?: boolean; owner?: string; grant?: string[]; revoke?: string[]; json?: boolean }): void {
  if (o.public && o.private) throw new Error('--public and --private contradict each other');
  const store = Store.open(o.store, { create: false });
  const known = store.hasDataset(datasetId);
  store.close();
  if (!known) throw new Error(`no dataset "${datasetId}" in ${o.store}`);
  const db = openDb(o.store)!;
  try {
    const users = new Users(db), rights = new DatasetRights(db);
    applyAccess(users, rights, datasetId, o);
    const acl = rights.acl(datasetId);
    const name = (id: string | null) => (id ? users.get(id)?.username ?? id : '-');
    print(o.json, acl, () => [`${datasetId}: ${acl.public ? 'public' : 'private'}, owner ${name(acl.owner)}`,
      ...acl.grants.map((g) => `  ${name(g.user)}: ${g.level}`)].join('\n'));
  } finally {
    db.close();
  }
}

export function applyAccess(users: Users, rights: DatasetRights, datasetId: string, o: { public?: boolean; private?: boolean; owner?: string; grant?: string[]; revoke?: string[] }): void {
  if (o.public || o.private || o.owner) {
    rights.set(datasetId, { ...(o.public || o.private ? { public: !!o.public } : {}), ...(o.owner ? { owner: userId(users, o.owner) } : {}) });
  }
  for (const g of o.grant ?? []) {
    const m = /^([^=:]+)[=:](view|edit|admin)$/.exec(g);
    if (!m) throw new Error(`--grant takes user=level (level view, edit or admin), got "${g}"`);
    rights.grant(datasetId, userId(users, m[1]), m[2] as GrantLevel, null);
  }
  for (const r of o.revoke ?? []) rights.revoke(datasetId, userId(users, r));
}

/** After an ingest: --public / --owner for the new datasets. */
export function setIngestAccess(storeDir: string, ids: string[], o: { public?: boolean; owner?: string }): void {
  if (!o.public && !o.owner) return;
  const db = openDb(storeDir)!;
  try {
    const users = new Users(db), rights = new DatasetRights(db);
    for (const id of ids) applyAccess(users, rights, id, { public: o.public, owner: o.owner });
  } finally {
    db.close();
  }
}
