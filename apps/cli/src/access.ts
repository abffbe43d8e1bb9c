/**
 * `vantage user …`, `vantage token create`, `vantage access …`: users and dataset rights of a store
 * (<store>/access.sqlite), or of a cluster's shared database when VANTAGE_DB names one (postgres://…, schema
 * `access`, as `vantage serve --db`).
 */
import fs from 'node:fs';
import path from 'node:path';
import { DatasetRights, Users, openAccessDb, type AccessDb, type GrantLevel } from '@vantage/access/store';
import { Store } from '@vantage/store';

/**
 * The store's access database. `create`: made with the folder when missing (users may come before the first
 * ingest); otherwise a store without one has no users, and a lookup must not leave a database behind.
 */
async function openDb(storeDir: string, create = true): Promise<AccessDb | null> {
  const shared = process.env.VANTAGE_DB;
  if (shared) return openAccessDb(shared);
  if (fs.existsSync(storeDir) && !fs.statSync(storeDir).isDirectory()) throw new Error(`${storeDir} is not a folder`);
  const file = path.join(storeDir, 'access.sqlite');
  if (!create && !fs.existsSync(file)) return null;
  return openAccessDb(file);
}

/** Fails (before any work) when --owner names no user of the store. */
export async function checkUser(storeDir: string, who: string): Promise<void> {
  const db = await openDb(storeDir, false);
  if (!db) throw new Error(`no user "${who}" (${storeDir} has no users yet)`);
  try {
    await userId(new Users(db), who);
  } finally {
    await db.close();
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
  const db = (await openDb(o.store))!;
  try {
    const password = await readPassword(o);
    const u = await new Users(db).create({ username, password, displayName: o.displayName, role: o.admin ? 'admin' : 'user' }).catch((e: Error) => { throw new Error(e.message); });
    print(o.json, u, () => `created ${u.role} ${u.username} (${u.id})`);
  } finally {
    await db.close();
  }
}

export async function userList(o: { store: string; json?: boolean }): Promise<void> {
  const db = await openDb(o.store, false);
  try {
    const list = db ? await new Users(db).list() : [];
    print(o.json, { users: list }, () => (list.length ? list.map((u) => `${u.username.padEnd(24)} ${u.role.padEnd(6)} ${u.id}`).join('\n') : 'no users'));
  } finally {
    await db?.close();
  }
}

export async function tokenCreate(username: string, o: { store: string; name?: string; days?: number; json?: boolean }): Promise<void> {
  const db = await openDb(o.store, false);
  if (!db) throw new Error(`no user "${username}" (${o.store} has no users yet)`);
  try {
    const users = new Users(db);
    const u = await users.byName(username);
    if (!u) throw new Error(`no user "${username}"`);
    const t = await users.createToken(u.id, o.name ?? 'cli', o.days);
    print(o.json, t, () => `${t.token}\n(keep it secret: it is shown only now; use it as "Authorization: Bearer <token>")`);
  } finally {
    await db.close();
  }
}

/** Resolve a user given by name or id. */
async function userId(users: Users, who: string): Promise<string> {
  const u = (await users.byName(who)) ?? (await users.get(who));
  if (!u) throw new Error(`no user "${who}"`);
  return u.id;
}

export async function accessCmd(datasetId: string, o: { store: string; public?: boolean; private?: boolean; owner?: string; grant?: string[]; revoke?: string[]; json?: boolean }): Promise<void> {
  if (o.public && o.private) throw new Error('--public and --private contradict each other');
  const store = Store.open(o.store, { create: false });
  const known = store.hasDataset(datasetId);
  store.close();
  if (!known) throw new Error(`no dataset "${datasetId}" in ${o.store}`);
  const db = (await openDb(o.store))!;
  try {
    const users = new Users(db), rights = new DatasetRights(db);
    await applyAccess(users, rights, datasetId, o);
    const acl = await rights.acl(datasetId);
    const names = new Map<string, string>();
    for (const id of [acl.owner, ...acl.grants.map((g) => g.user)]) if (id) names.set(id, (await users.get(id))?.username ?? id);
    const name = (id: string | null) => (id ? names.get(id) ?? id : '-');
    print(o.json, acl, () => [`${datasetId}: ${acl.public ? 'public' : 'private'}, owner ${name(acl.owner)}`,
      ...acl.grants.map((g) => `  ${name(g.user)}: ${g.level}`)].join('\n'));
  } finally {
    await db.close();
  }
}

export async function applyAccess(users: Users, rights: DatasetRights, datasetId: string, o: { public?: boolean; private?: boolean; owner?: string; grant?: string[]; revoke?: string[] }): Promise<void> {
  if (o.public || o.private || o.owner) {
    await rights.set(datasetId, { ...(o.public || o.private ? { public: !!o.public } : {}), ...(o.owner ? { owner: await userId(users, o.owner) } : {}) });
  }
  for (const g of o.grant ?? []) {
    const m = /^([^=:]+)[=:](view|edit|admin)$/.exec(g);
    if (!m) throw new Error(`--grant takes user=level (level view, edit or admin), got "${g}"`);
    await rights.grant(datasetId, await userId(users, m[1]), m[2] as GrantLevel, null);
  }
  for (const r of o.revoke ?? []) await rights.revoke(datasetId, await userId(users, r));
}

/** After an ingest: --public / --owner for the new datasets. */
export async function setIngestAccess(storeDir: string, ids: string[], o: { public?: boolean; owner?: string }): Promise<void> {
  if (!o.public && !o.owner) return;
  const db = (await openDb(storeDir))!;
  try {
    const users = new Users(db), rights = new DatasetRights(db);
    for (const id of ids) await applyAccess(users, rights, id, { public: o.public, owner: o.owner });
  } finally {
    await db.close();
  }
}
