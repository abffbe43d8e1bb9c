/**
 * `vantage user …`, `vantage token create`, `vantage access …`: users and dataset rights of a store
 * (<store>/access.sqlite), or of a cluster's shared database when --db (VANTAGE_DB) names one (postgres://…,
 * schema `access`, as `vantage serve --db`); `vantage access` then checks the dataset id against the shared
 * catalog (Store.connect with --storage and --db, the store folder being this host's local copy).
 */
import fs from 'node:fs';
import path from 'node:path';
import { DatasetRights, Users, openAccessDb, type AccessDb, type GrantLevel } from '@vantage/access/store';
import { clusterSettings } from '@vantage/cluster/config';
import { Store } from '@vantage/store';

/** Where the users and rights are: --db / VANTAGE_DB (the one home of the flag: @vantage/cluster/config), else the store folder. */
export interface AccessTarget {
  store?: string;
  db?: string;
}

/** The shared database's URL when --db / VANTAGE_DB is set; else the store folder, which is then required. */
async function sharedDb(o: AccessTarget): Promise<string | undefined> {
  const { db } = await clusterSettings({ db: o.db });
  if (!db && !o.store) throw new Error('--store <dir> is required (the store whose users and rights these are), or --db (VANTAGE_DB) for a cluster\'s shared database');
  return db;
}

/**
 * The store's access database (or the shared one, `db`). `create`: made with the folder when missing (users
 * may come before the first ingest); otherwise a store without one has no users, and a lookup must not leave a
 * database behind.
 */
async function openDb(storeDir: string | undefined, create = true, db?: string): Promise<AccessDb | null> {
  if (db) return openAccessDb(db);
  if (!storeDir) throw new Error('--store <dir> is required');
  if (fs.existsSync(storeDir) && !fs.statSync(storeDir).isDirectory()) throw new Error(`${storeDir} is not a folder`);
  const file = path.join(storeDir, 'access.sqlite');
  if (!create && !fs.existsSync(file)) return null;
  return openAccessDb(file);
}

/** Fails (before any work) when --owner names no user of the store (or of the shared database `shared`). */
export async function checkUser(storeDir: string, who: string, shared?: string): Promise<void> {
  const db = await openDb(storeDir, false, shared);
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

export async function userAdd(username: string, o: AccessTarget & { admin?: boolean; displayName?: string; passwordStdin?: boolean; json?: boolean }): Promise<void> {
  const db = (await openDb(o.store, true, await sharedDb(o)))!;
  try {
    const password = await readPassword(o);
    const u = await new Users(db).create({ username, password, displayName: o.displayName, role: o.admin ? 'admin' : 'user' }).catch((e: Error) => { throw new Error(e.message); });
    print(o.json, u, () => `created ${u.role} ${u.username} (${u.id})`);
  } finally {
    await db.close();
  }
}

export async function userList(o: AccessTarget & { json?: boolean }): Promise<void> {
  const db = await openDb(o.store, false, await sharedDb(o));
  try {
    const list = db ? await new Users(db).list() : [];
    print(o.json, { users: list }, () => (list.length ? list.map((u) => `${u.username.padEnd(24)} ${u.role.padEnd(6)} ${u.id}`).join('\n') : 'no users'));
  } finally {
    await db?.close();
  }
}

export async function tokenCreate(username: string, o: AccessTarget & { name?: string; days?: number; json?: boolean }): Promise<void> {
  const db = await openDb(o.store, false, await sharedDb(o));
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

export async function accessCmd(datasetId: string, o: AccessTarget & { storage?: string; public?: boolean; private?: boolean; owner?: string; grant?: string[]; revoke?: string[]; json?: boolean }): Promise<void> {
  if (o.public && o.private) throw new Error('--public and --private contradict each other');
  const shared = await sharedDb(o);
  if (!(await knownDataset(datasetId, o, shared))) throw new Error(`no dataset "${datasetId}" in ${shared ? 'the shared catalog' : o.store}`);
  const db = (await openDb(o.store, true, shared))!;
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

/**
 * Whether the dataset exists: in the store folder's catalog, or with a shared database in the cluster's catalog
 * (Store.connect: the local folder `--store` keeps its copy of it; a PostgreSQL catalog needs the storage of
 * its payloads too, --storage / VANTAGE_STORAGE).
 */
async function knownDataset(datasetId: string, o: AccessTarget & { storage?: string }, shared: string | undefined): Promise<boolean> {
  if (!shared) {
    const store = Store.open(o.store!, { create: false });
    try {
      return store.hasDataset(datasetId);
    } finally {
      store.close();
    }
  }
  const { storage } = await clusterSettings({ db: shared, storage: o.storage });
  if (!storage) throw new Error('--db: the dataset is looked up in the cluster\'s catalog, which is opened with the storage of its payloads: give --storage (or VANTAGE_STORAGE) too');
  if (!o.store) throw new Error('--store <dir> is required: with --db, this host\'s local folder (it keeps a copy of the shared catalog, as `vantage serve --store`)');
  // Only a lookup: no payload cache.
  const store = await Store.connect(o.store, { create: true, storage, db: shared, cacheBytes: 0 });
  try {
    return store.hasDataset(datasetId);
  } finally {
    await store.close();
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

/** After an ingest (once published): --public / --owner for the new datasets, in the store's access database or the shared one. */
export async function setIngestAccess(storeDir: string, ids: string[], o: { public?: boolean; owner?: string }, shared?: string): Promise<void> {
  if (!o.public && !o.owner) return;
  const db = (await openDb(storeDir, true, shared))!;
  try {
    const users = new Users(db), rights = new DatasetRights(db);
    for (const id of ids) await applyAccess(users, rights, id, { public: o.public, owner: o.owner });
  } finally {
    await db.close();
  }
}
