/**
 * Cluster mode end to end, every part a real process started by the test (packages/cluster/src/local.ts) in a
 * fresh temp folder on free loopback ports: SeaweedFS (S3), PostgreSQL, Redis, two `vantage serve` replicas
 * behind nginx. An ingest coordinated here publishes into S3 + PostgreSQL and must give the same nodes, byte
 * for byte, as a single-host ingest of the same file into a plain store folder; a replica SIGKILLed in the middle
 * of a request burst must cost the clients nothing (nginx passes its requests to the other replica).
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { freePort, startLocalCluster, type LocalCluster } from '@vantage/cluster';
import { ingest } from '@vantage/lod';
import { Store } from '@vantage/store';
import { REPO_ROOT, sharedData } from './data.ts';

const CLI = path.join(REPO_ROOT, 'apps/cli/bin/vantage.js');
const REAL = sharedData('pdal/autzen_trim.laz');

describe('cluster mode: S3 + PostgreSQL + Redis, 2 replicas behind nginx', () => {
  let tmp: string;
  let c: LocalCluster | null = null;
  let scene: string;

  beforeAll(async () => {
    tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-'));
    scene = path.join(tmp, 'scene.laz');
    const g = spawnSync(process.execPath, [CLI, 'generate', '--points', '150k', '--seed', '7', '--out', scene, '--json'], { encoding: 'utf8', cwd: REPO_ROOT, timeout: 60_000 });
    expect(g.status, g.stderr).toBe(0);
    c = await startLocalCluster({ dir: path.join(tmp, 'cluster'), port: await freePort(), servers: 2, workers: 0 });
    // This process is the ingest's coordinator host: it joins the cluster as any host does, by its environment.
    Object.assign(process.env, c.env);
  }, 150_000);

  afterAll(async () => {
    await c?.stop();
    if (tmp) fs.rmSync(tmp, { recursive: true, force: true });
  }, 60_000);

  it('every part answers and the replicas are behind nginx', async () => {
    expect(c!.servers).toHaveLength(2);
    expect(c!.storage).toMatch(/^s3:\/\/vantage\?endpoint=http:\/\/127\.0\.0\.1:\d+$/);
    expect(c!.db).toMatch(/^postgres:\/\//);
    expect(c!.redis).toMatch(/^redis:\/\/127\.0\.0\.1:\d+$/);
    expect(c!.nginx.upstreams).toEqual(c!.servers.map((s) => new URL(s.url).host));
    const r = await fetch(`${c!.url}/api/datasets`);
    expect(r.status).toBe(200);
  });

  it('an ingest into S3 + PostgreSQL gives the nodes of a single-host ingest, byte for byte', async () => {
    const opts = { workers: 2, memory: 256 * 2 ** 20 };
    for (const [id, file] of [['autzen', REAL], ['scene', scene]] as const) {
      const ref = await ingest(path.join(tmp, 'single'), [file], { id, ...opts });
      const got = await ingest(path.join(tmp, 'coordinator'), [file], {
        id, ...opts,
        openStore: (dir) => Store.connect(dir, { create: true, storage: c!.storage, db: c!.db }),
      });
      expect(got.dataset.pointCount).toBe(ref.dataset.pointCount);
      expect(got.dataset.nodeCount).toBe(ref.dataset.nodeCount);
    }
    // A reader of its own (another host's view): catalog from PostgreSQL, payloads from S3.
    const single = Store.open(path.join(tmp, 'single'), { create: false });
    const reader = await Store.connect(path.join(tmp, 'reader'), { create: true, storage: c!.storage, db: c!.db });
    try {
      expect(reader.storage).not.toBeNull();
      expect(reader.listDatasets().map((d) => d.id).sort()).toEqual(['autzen', 'scene']);
      for (const id of ['autzen', 'scene']) {
        const want = single.nodes(id);
        const have = reader.nodes(id);
        expect(have.map((n) => [n.key, n.numPoints, n.byteSize])).toEqual(want.map((n) => [n.key, n.numPoints, n.byteSize]));
        for (let i = 0; i < want.length; i++) {
          const a = single.readNodePayload(id, want[i]);
          const b = await reader.readNodePayloadAsync(id, have[i]);
          if (!a.equals(b)) throw new Error(`${id} node ${want[i].key}: the cluster's payload differs from the single-host one`);
        }
      }
      // The reader's folder holds no payload files: they came from object storage.
      const local = fs.readdirSync(path.join(tmp, 'reader', 'datasets'));
      expect(local.filter((d) => fs.existsSync(path.join(tmp, 'reader', 'datasets', d, 'nodes.bin')))).toEqual([]);
    } finally {
      single.close();
      await reader.close();
    }
  }, 150_000);

  it('a replica SIGKILLed in the middle of a request burst: every request of the burst succeeds through nginx', async () => {
    const victim = c!.servers[1];
    const N = 300;
    let done = 0;
    let killed = false;
    const statuses: number[] = [];
    const one = async (): Promise<void> => {
      const r = await fetch(`${c!.url}/api/datasets`);
      await r.arrayBuffer();
      statuses.push(r.status);
      if (++done === N / 3 && !killed) {
        killed = true;
        process.kill(victim.pid, 'SIGKILL');
      }
    };
    const lanes = Array.from({ length: 12 }, async () => {
      while (statuses.length + 12 <= N) await one();
    });
    await Promise.all(lanes);
    expect(killed).toBe(true);
    expect(statuses.filter((s) => s !== 200)).toEqual([]);
    // A replica in its place, and nginx pointed at the replicas that answer.
    const fresh = await c!.addServer();
    expect(c!.nginx.upstreams).toContain(new URL(fresh.url).host);
    expect(c!.nginx.upstreams).not.toContain(new URL(victim.url).host);
  }, 120_000);
});
