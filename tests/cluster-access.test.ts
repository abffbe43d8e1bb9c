/**
 * Users, rights and uploads in cluster mode, on a local cluster started by the test (packages/cluster/src/local.ts:
 * SeaweedFS, PostgreSQL, Redis, two `vantage serve` replicas behind nginx, no workers) in a fresh temp folder on
 * free loopback ports:
 * - `vantage user add`, `vantage token create`, `vantage ingest --public --owner` and `vantage access` with --db
 *   write the shared access database (what every replica reads), checked through `AccessControl.open({ db })`;
 *   `vantage access` looks the dataset up in the shared catalog (an unknown id is refused), `--owner` naming
 *   nobody fails before any work.
 * - A tus upload through nginx (its requests round robin over the replicas, its bytes in the shared storage); the
 *   replica that gets the last byte ingests it and publishes through the shared storage and catalog, so both
 *   serve the dataset with the same node bytes. With a `vantage worker` connected, the upload's ingest tasks run on it.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import * as tus from 'tus-js-client';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { AccessControl } from '@vantage/access';
import { freePort, startLocalCluster, type LocalCluster } from '@vantage/cluster';
import { UploadsDb } from '@vantage/uploads';
import { REPO_ROOT, sharedData } from './data.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const REAL = sharedData('pdal/autzen_trim.laz');
const PASSWORD = 'ann cluster access password 7';

/** The caller's environment without any cluster setting: each command below names its own (--db, --storage). */
const PLAIN = Object.fromEntries(Object.entries(process.env).filter(([k]) => !/^VANTAGE_(STORAGE|DB|REDIS)$/.test(k))) as Record<string, string>;

describe('cluster mode: users, rights and uploads on the shared database', () => {
  let tmp: string;
  let c: LocalCluster | null = null;
  /** S3 credentials only (what a host of the cluster has in its environment). */
  let creds: Record<string, string> = {};
  let local: string;

  function vantage(args: string[], o: { input?: string; env?: Record<string, string> } = {}): { status: number | null; stdout: string; stderr: string } {
    const r = spawnSync(process.execPath, [CLI, ...args], { cwd: REPO_ROOT, env: { ...PLAIN, ...creds, ...o.env }, input: o.input, encoding: 'utf8', timeout: 90_000 });
    return { status: r.status, stdout: r.stdout, stderr: r.stderr };
  }
  const json = (r: { status: number | null; stdout: string; stderr: string }): any => {
    expect(r.status, r.stderr).toBe(0);
    return JSON.parse(r.stdout);
  };
  async function withAccess<T>(fn: (a: AccessControl) => Promise<T>): Promise<T> {
    const a = await AccessControl.open({ db: c!.db, datasetExists: () => true });
    try {
      return await fn(a);
    } finally {
      await a.close();
    }
  }

  /** The status of a GET once it is `want`, or the last one after 10 s (a replica refreshes its catalog copy every second). */
  async function statusWithin(url: string, want: number, headers: Record<string, string> = {}): Promise<number> {
    const t0 = Date.now();
    for (;;) {
      const r = await fetch(url, { headers });
      await r.arrayBuffer();
      if (r.status === want || Date.now() - t0 > 10_000) return r.status;
      await new Promise((res) => setTimeout(res, 200));
    }
  }

  beforeAll(async () => {
    tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-access-'));
    local = path.join(tmp, 'host');
    c = await startLocalCluster({ dir: path.join(tmp, 'cluster'), port: await freePort(), servers: 2, workers: 0 });
    creds = Object.fromEntries(Object.entries(c.env).filter(([k]) => k.startsWith('AWS_')));
  }, 150_000);

  afterAll(async () => {
    await c?.stop();
    fs.rmSync(tmp, { recursive: true, force: true });
  }, 60_000);

  it('vantage user add / token create / ingest --public --owner / access with --db write the shared access database', async () => {
    const ann = json(vantage(['user', 'add', 'ann', '--db', c!.db, '--password-stdin', '--json'], { input: `${PASSWORD}\n` }));
    expect(ann.username).toBe('ann');
    // VANTAGE_DB does the same as --db (the one home of the flags); no --store needed for users.
    const bob = json(vantage(['user', 'add', 'bob', '--json'], { env: { VANTAGE_DB: c!.db, VANTAGE_PASSWORD: 'bob cluster password 8' } }));
    const listed = json(vantage(['user', 'list', '--db', c!.db, '--json']));
    expect(listed.users.map((u: { username: string }) => u.username).sort()).toEqual(['ann', 'bob']);
    await withAccess(async (a) => {
      expect((await a.users.byName('ann'))?.id).toBe(ann.id);
    });

    // --owner naming nobody of the shared database fails before any work (nothing published).
    const bad = vantage(['ingest', REAL, '--into', local, '--dataset', 'nobodys', '--storage', c!.storage, '--db', c!.db, '--owner', 'nobody', '--json']);
    expect(bad.status).not.toBe(0);
    expect(bad.stderr).toMatch(/no user "nobody"/);

    const ing = json(vantage(['ingest', REAL, '--into', local, '--dataset', 'autzen', '--workers', '2', '--memory', '256M', '--storage', c!.storage, '--db', c!.db, '--public', '--owner', 'ann', '--json']));
    expect(ing.datasets[0].id).toBe('autzen');
    await withAccess(async (a) => {
      const acl = await a.datasets.acl('autzen');
      expect(acl.owner).toBe(ann.id);
      expect(acl.public).toBe(true);
    });
    // Every replica serves it to anyone (public) once its catalog copy caught up (about a second).
    for (const s of c!.servers) expect(await statusWithin(`${s.url}/api/datasets/autzen`, 200)).toBe(200);

    const changed = json(vantage(['access', 'autzen', '--store', local, '--db', c!.db, '--storage', c!.storage, '--private', '--grant', 'bob=edit', '--json']));
    expect(changed.public).toBe(false);
    await withAccess(async (a) => {
      const acl = await a.datasets.acl('autzen');
      expect(acl.public).toBe(false);
      expect(acl.owner).toBe(ann.id);
      expect(acl.grants).toEqual([expect.objectContaining({ user: bob.id, level: 'edit' })]);
    });
    // Private now: anonymous clients no longer see it on any replica (rights are read per request).
    for (const s of c!.servers) expect((await fetch(`${s.url}/api/datasets/autzen`)).status).toBe(404);

    // The id is checked against the shared catalog: an unknown one is refused, nothing written.
    const unknown = vantage(['access', 'no-such', '--store', local, '--db', c!.db, '--storage', c!.storage, '--public']);
    expect(unknown.status).toBe(1);
    expect(unknown.stderr).toMatch(/no dataset "no-such" in the shared catalog/);
    await withAccess(async (a) => expect((await a.datasets.acl('no-such')).owner).toBeNull());
    // A shared catalog needs its storage: a clear error naming the flag.
    const noStorage = vantage(['access', 'autzen', '--store', local, '--db', c!.db]);
    expect(noStorage.status).toBe(1);
    expect(noStorage.stderr).toMatch(/--storage \(or VANTAGE_STORAGE\)/);
  }, 120_000);

  /**
   * Uploads the real file through nginx as ann and waits for its end; then checks both replicas serve the
   * dataset with the same node bytes. Returns the dataset id.
   */
  async function uploadAndServe(filename: string): Promise<string> {
    const tok = json(vantage(['token', 'create', 'ann', '--db', c!.db, '--name', filename, '--json']));
    const auth = { authorization: `Bearer ${tok.token}` };
    const data = fs.readFileSync(REAL);
    const id = await new Promise<string>((resolve, reject) => {
      const up = new tus.Upload(data, {
        endpoint: `${c!.url}/api/uploads`, metadata: { filename }, headers: auth, chunkSize: 256 * 1024, retryDelays: [],
        onSuccess: () => resolve(up.url!.split('/').pop()!),
        onError: reject,
      });
      up.start();
    });
    let status: any;
    const t0 = Date.now();
    for (;;) {
      status = await (await fetch(`${c!.url}/api/uploads/${id}`, { headers: auth })).json();
      if (['published', 'failed', 'cancelled'].includes(status.status)) break;
      if (Date.now() - t0 > 60_000) throw new Error(`upload still ${status.status} after 60 s`);
      await new Promise((r) => setTimeout(r, 250));
    }
    expect(status.status, JSON.stringify(status)).toBe('published');
    const dataset = status.dataset as string;
    // The replica that took the upload (its row names the server's pid) and the other one.
    const udb = await UploadsDb.open(c!.db);
    const row = await udb.get(id).finally(() => udb.close());
    const receiver = c!.servers.find((s) => s.pid === row!.worker);
    expect(receiver, `no replica has pid ${row!.worker}`).toBeDefined();
    const other = c!.servers.find((s) => s !== receiver)!;
    // The uploader's private dataset, in the shared access database.
    await withAccess(async (a) => expect((await a.datasets.acl(dataset)).owner).toBe((await a.users.byName('ann'))!.id));

    // The other replica sees it within its catalog refresh (about a second).
    const hUrl = `${other.url}/api/datasets/${dataset}/hierarchy?depth=3`;
    expect(await statusWithin(hUrl, 200, auth), `${other.name}: ${dataset} not served`).toBe(200);
    const h = await (await fetch(hUrl, { headers: auth })).json();
    expect(h.nodes.length).toBeGreaterThan(1);
    for (const n of h.nodes.slice(0, 4) as { key: string }[]) {
      const u = `/api/datasets/${dataset}/v/${h.version}/nodes/${n.key}`;
      const [a, b] = await Promise.all([receiver!, other].map(async (s) => {
        const r = await fetch(`${s.url}${u}`, { headers: { ...auth, 'accept-encoding': 'br' } });
        expect(r.status, `${s.name} ${u}`).toBe(200);
        return Buffer.from(await r.arrayBuffer());
      }));
      expect(b.length).toBeGreaterThan(0);
      expect(b.equals(a)).toBe(true);
    }
    return dataset;
  }

  it('an upload through nginx becomes a dataset the other replica serves (payloads in S3, catalog in PostgreSQL)', async () => {
    // No `vantage worker` connected: the replica that got the last byte builds it itself.
    expect(await uploadAndServe('uploaded-autzen.laz')).toBe('uploaded-autzen');
  }, 120_000);

  it('with a `vantage worker` connected, an upload\'s ingest tasks run on it', async () => {
    const w = await c!.addWorker();
    const log = path.join(w.dir, `${w.name}.log`);
    expect(fs.readFileSync(log, 'utf8')).not.toMatch(/task done/);
    expect(await uploadAndServe('queued-autzen.laz')).toBe('queued-autzen');
    // The worker ran the ingest's tasks (distribution parts, chunks, merges), one line per task in its log.
    expect(fs.readFileSync(log, 'utf8')).toMatch(/task done: /);
  }, 120_000);
});
