/**
 * startNginx against real nginx and two small HTTP replicas: requests spread over both, a replica that dies
 * costs GET clients nothing (nginx passes the request to the other), a POST that reached a replica which then
 * died is not run a second time elsewhere, setUpstreams reloads, event streams pass unbuffered, and the
 * balancer tells the replicas who asked.
 */
import fs from 'node:fs';
import http from 'node:http';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startNginx, workerPids, type RunningNginx } from '../src/services/nginx.ts';
import { freePort, tcpOpen } from '../src/services/process.ts';

/** A GET on a connection of its own (no keep-alive pool), its body as text. */
const freshGet = (url: string): Promise<string> =>
  new Promise((resolve, reject) => {
    http.get(url, { agent: false }, (res) => {
      let body = '';
      res.setEncoding('utf8').on('data', (d) => (body += d)).on('end', () => resolve(body));
    }).on('error', reject);
  });

interface Replica { name: string; server: http.Server; port: number; posts: number; forwardedFor: string[] }

async function replica(name: string): Promise<Replica> {
  const r: Replica = { name, server: http.createServer(), port: 0, posts: 0, forwardedFor: [] };
  r.server.keepAliveTimeout = 65_000;
  r.server.on('request', (req, res) => {
    r.forwardedFor.push(String(req.headers['x-forwarded-for'] ?? ''));
    if (req.url === '/events') {
      res.writeHead(200, { 'Content-Type': 'text/event-stream', 'X-Accel-Buffering': 'no' });
      res.write('data: first\n\n');
      setTimeout(() => res.end('data: second\n\n'), 6000);
      return;
    }
    if (req.method === 'POST' && req.url === '/hang') {
      // The replica takes the write and dies before it answers (SIGKILL mid-request).
      r.posts++;
      setTimeout(() => req.socket.destroy(), 100);
      return;
    }
    res.setHeader('Content-Type', 'text/plain');
    res.end(name);
  });
  await new Promise<void>((resolve) => r.server.listen(0, '127.0.0.1', resolve));
  r.port = (r.server.address() as { port: number }).port;
  return r;
}

const kill = (r: Replica) => new Promise<void>((resolve) => { r.server.closeAllConnections(); r.server.close(() => resolve()); });

describe('startNginx', () => {
  let dir: string;
  let a: Replica, b: Replica, c: Replica;
  let lb: RunningNginx | null = null;
  beforeAll(async () => {
    dir = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-nginx-'));
    [a, b, c] = await Promise.all([replica('a'), replica('b'), replica('c')]);
    lb = await startNginx({ dir, port: await freePort(), upstreams: [`127.0.0.1:${a.port}`, `127.0.0.1:${b.port}`] });
  });
  afterAll(async () => {
    await lb?.stop();
    for (const r of [a, b, c]) if (r?.server.listening) await kill(r);
    fs.rmSync(dir, { recursive: true, force: true });
  });

  it('spreads requests over the replicas and forwards the client address', async () => {
    const seen = new Set<string>();
    for (let i = 0; i < 8; i++) seen.add(await (await fetch(`${lb!.url}/x`)).text());
    expect([...seen].sort()).toEqual(['a', 'b']);
    expect(a.forwardedFor.concat(b.forwardedFor)).toContain('127.0.0.1');
    expect(fs.readFileSync(path.join(dir, 'nginx.conf'), 'utf8')).toContain('proxy_next_upstream error timeout http_502 http_503');
  });

  it('spreads uploads and panoramas too: no client affinity (their state is in the shared storage)', async () => {
    const seen = new Set<string>();
    for (let i = 0; i < 6; i++) seen.add(await (await fetch(`${lb!.url}/api/uploads/u${i}`)).text());
    for (let i = 0; i < 6; i++) seen.add(await (await fetch(`${lb!.url}/api/panoramas/v/k${i}.jpg`)).text());
    expect([...seen].sort()).toEqual(['a', 'b']);
    expect(fs.readFileSync(path.join(dir, 'nginx.conf'), 'utf8')).not.toContain('hash ');
  });

  it('passes change streams through as they are written, not at their end', async () => {
    const t0 = Date.now();
    const res = await fetch(`${lb!.url}/events`);
    const reader = res.body!.getReader();
    const first = new TextDecoder().decode((await reader.read()).value);
    expect(first).toContain('first');
    // Buffered, it would arrive with the stream's end, 6 s after the start; the margin is for a loaded machine.
    expect(Date.now() - t0).toBeLessThan(4000);
    await reader.cancel();
  });

  it('a replica that dies costs GET clients nothing; a POST it took is not run again elsewhere', async () => {
    await kill(b);
    const answers = await Promise.all(Array.from({ length: 20 }, () => fetch(`${lb!.url}/y`).then(async (r) => [r.status, await r.text()])));
    expect(answers.every(([s, t]) => s === 200 && t === 'a')).toBe(true);
    // The write reached replica a, which died before answering: the client gets 502 (no acknowledgement), and
    // nginx does not replay it on another replica.
    const before = a.posts;
    const r = await fetch(`${lb!.url}/hang`, { method: 'POST', body: 'x' });
    expect(r.status).toBe(502);
    expect(a.posts).toBe(before + 1);
  });

  // Regression: setUpstreams used to resolve on the first answer of the new generation while nginx's old workers
  // still accepted connections with the old replicas (a dead, b marked failed): 502 in 2 of 3 full runs.
  it('setUpstreams reloads with the new replicas', async () => {
    // nginx's master starts the new workers, sleeps 100 ms, then tells the old ones to quit: whenever
    // setUpstreams resolves, no worker of an older configuration may accept connections any more (each has left
    // or is shutting down). Several reloads, since one lands in that window only sometimes.
    const serving = (pids: number[]) => pids.filter((p) => { try { return !fs.readFileSync(`/proc/${p}/cmdline`, 'utf8').includes('shutting down'); } catch { return false; } });
    for (let i = 0; i < 6; i++) {
      const oldWorkers = workerPids(lb!.pid);
      expect(oldWorkers.length).toBeGreaterThan(0);
      await lb!.setUpstreams([`127.0.0.1:${c.port}`]);
      expect(serving(oldWorkers)).toEqual([]);
    }
    expect(lb!.upstreams).toEqual([`127.0.0.1:${c.port}`]);
    const seen = new Set<string>();
    // Fresh connections: after a reload nginx's old workers close their idle keep-alive connections, and a pooled
    // one reused at that moment is reset (fetch drops a Connection header, so it pooled them anyway).
    for (let i = 0; i < 4; i++) seen.add(await freshGet(`${lb!.url}/z`));
    expect([...seen]).toEqual(['c']);
    await expect(lb!.setUpstreams(['not an address'])).rejects.toThrow(/upstreams: "not an address" is not host:port/);
  });

  it('stop ends nginx and frees its port', async () => {
    const port = Number(new URL(lb!.url).port);
    await lb!.stop();
    lb = null;
    expect(await tcpOpen(port)).toBe(false);
  });
});
