/**
 * scripts/cluster.sh as a user runs it: `up` returns once every part answers and leaves them running detached,
 * `up` again leaves a running cluster as it is, `status` says which part does not answer (exit 3), `up` then
 * starts it again on its data with the same ports, and `down` stops every process. A fresh folder and a free
 * port (VANTAGE_CLUSTER_DIR, VANTAGE_CLUSTER_PORT); one server and one worker keep it short.
 */
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { alive, freePort } from '@vantage/cluster';
import { REPO_ROOT } from './data.ts';

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-cluster-sh-'));

interface Part { name: string; pid: number; url: string }
describe('scripts/cluster.sh', () => {
  let env: NodeJS.ProcessEnv;
  const sh = (cmd: string) => spawnSync('bash', ['scripts/cluster.sh', cmd], { cwd: REPO_ROOT, env, encoding: 'utf8', timeout: 150_000 });
  const parts = (): Part[] => JSON.parse(fs.readFileSync(path.join(dir, 'cluster.json'), 'utf8')).parts;
  let all: Part[] = [];

  afterAll(() => {
    if (env) sh('down');
    // Whatever happened: no process of this test outlives it.
    for (const p of all) if (alive(p.pid)) process.kill(p.pid, 'SIGKILL');
    fs.rmSync(dir, { recursive: true, force: true });
  }, 60_000);

  it('up, up again, status, a part down, up, down', async () => {
    const port = await freePort();
    env = { ...process.env, VANTAGE_CLUSTER_DIR: dir, VANTAGE_CLUSTER_PORT: String(port), VANTAGE_CLUSTER_SERVERS: '1', VANTAGE_CLUSTER_WORKERS: '1', VANTAGE_CLUSTER_NO_SETUP: '1' };
    const up = sh('up');
    expect(up.status, up.stderr).toBe(0);
    expect(up.stdout).toContain(`the cluster is up: http://127.0.0.1:${port} (1 servers, 1 workers)`);
    all = parts();
    expect(all.map((p) => p.name)).toEqual(['seaweedfs', 'postgres', 'redis', 'server-1', 'worker-1', 'nginx']);
    // Detached: the parts run after the script has returned; nginx answers with the API.
    expect(all.every((p) => alive(p.pid))).toBe(true);
    expect((await fetch(`http://127.0.0.1:${port}/api/datasets`)).status).toBe(200);
    expect(fs.statSync(path.join(dir, 'cluster.json')).mode & 0o077).toBe(0);

    const again = sh('up');
    expect(again.status).toBe(0);
    expect(again.stdout).toContain('the cluster is up already');
    expect(parts().map((p) => p.pid)).toEqual(all.map((p) => p.pid));

    const server = all.find((p) => p.name === 'server-1')!;
    process.kill(server.pid, 'SIGKILL');
    await new Promise((r) => setTimeout(r, 300));
    const status = sh('status');
    expect(status.status).toBe(3);
    expect(status.stdout).toMatch(/server-1 +http:\/\/127\.0\.0\.1:\d+ +DOWN/);
    expect(status.stdout).toMatch(/nginx +http:\/\/127\.0\.0\.1:\d+ +answers/);

    const restart = sh('up');
    expect(restart.status, restart.stderr).toBe(0);
    expect(restart.stderr).toContain('server-1 not answering; restarting the cluster on its data');
    const after = parts();
    // The same addresses as before (clients' URLs stay valid; a worker has none).
    const addresses = (ps: Part[]) => ps.filter((p) => p.name !== 'worker-1').map((p) => `${p.name} ${p.url.replace(/\/\/[^@/]*@/, '//')}`);
    expect(addresses(after)).toEqual(addresses(all));
    all = [...all, ...after];
    expect(sh('status').status).toBe(0);

    const down = sh('down');
    expect(down.status).toBe(0);
    await new Promise((r) => setTimeout(r, 300));
    expect(after.filter((p) => alive(p.pid)).map((p) => p.name)).toEqual([]);
    expect(sh('status').status).toBe(3);
  }, 240_000);
});
