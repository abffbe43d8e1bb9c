/**
 * startSeaweedfs: authenticated S3 on loopback, stopped whole; a detached server (scripts/cluster.sh) survives
 * a restart on the same folder with its objects and the same keys (its clients' environment stays valid).
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { listBuckets, openBlobStore } from '@vantage/storage';
import { startSeaweedfs, type SeaweedfsService } from '../src/index.ts';

const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'seaweedfs-service-'));
const running: SeaweedfsService[] = [];
afterAll(async () => {
  for (const s of running) await s.stop();
  fs.rmSync(dir, { recursive: true, force: true });
});

const alive = (pid: number) => {
  try {
    process.kill(pid, 0);
    return true;
  } catch {
    return false;
  }
};

describe('startSeaweedfs', () => {
  it('answers signed requests only, keeps its objects over a detached restart, and stops whole', async () => {
    const a = await startSeaweedfs({ dir, detached: true });
    running.push(a);
    expect(a.endpoint).toMatch(/^http:\/\/127\.0\.0\.1:\d+$/);
    expect(a.url).toBe(a.endpoint);
    expect(a.env).toEqual({ AWS_ACCESS_KEY_ID: a.accessKey, AWS_SECRET_ACCESS_KEY: a.secretKey });
    expect(a.storageUrl('vantage', '/cluster/')).toBe(`s3://vantage/cluster?endpoint=${a.endpoint}`);
    expect(fs.readFileSync(path.join(dir, 'seaweedfs.pid'), 'utf8').trim()).toBe(String(a.pid));
    await expect(listBuckets({ endpoint: a.endpoint, credentials: { accessKeyId: a.accessKey, secretAccessKey: 'wrong' } })).rejects.toThrow(/ListBuckets at http:\/\/127\.0\.0\.1:\d+ failed: \w+ \(HTTP 403\)/);
    const b = openBlobStore(a.storageUrl('vantage'), { credentials: { accessKeyId: a.accessKey, secretAccessKey: a.secretKey } });
    await b.put('kept/object', Buffer.from('still here'));
    await b.close();
    await a.stop();
    running.pop();
    expect(alive(a.pid)).toBe(false);
    expect(fs.existsSync(path.join(dir, 'seaweedfs.pid'))).toBe(false);

    const c = await startSeaweedfs({ dir });
    running.push(c);
    expect([c.accessKey, c.secretKey]).toEqual([a.accessKey, a.secretKey]);
    expect(c.readyMs).toBeLessThan(30_000);
    const d = openBlobStore(c.storageUrl('vantage'), { credentials: { accessKeyId: c.accessKey, secretAccessKey: c.secretKey } });
    expect((await d.get('kept/object')).toString()).toBe('still here');
    await d.close();
  }, 120_000);
});
