/**
 * S3BlobStore against a real SeaweedFS (started here on free loopback ports, stopped in afterAll): the same
 * contract as the local folder, list pages of 3 keys so paging is exercised, signed requests, clear errors.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { startSeaweedfs, type SeaweedfsService } from '@vantage/cluster';
import { ListMultipartUploadsCommand, UploadPartCommand, type S3Client } from '@aws-sdk/client-s3';
import { S3BlobStore, openBlobStore } from '@vantage/storage';
import { blobStoreContract } from './contract.ts';

let sw: SeaweedfsService;
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'blob-s3-'));
let n = 0;
beforeAll(async () => {
  sw = await startSeaweedfs({ dir });
  Object.assign(process.env, sw.env);
}, 120_000);
afterAll(async () => {
  await sw?.stop();
  fs.rmSync(dir, { recursive: true, force: true });
});

// Each store gets a bucket it has to create (and a prefix), so bucket creation and prefixing are in every case.
blobStoreContract('S3BlobStore on SeaweedFS', async () => openBlobStore(sw.storageUrl(`contract-${++n}`, 'stores/one'), { pageSize: 3 }));

describe('S3BlobStore specifics', () => {
  it('keeps keys under its prefix, and two prefixes of one bucket apart', async () => {
    const a = openBlobStore(sw.storageUrl('shared-bucket', 'a'));
    const b = openBlobStore(sw.storageUrl('shared-bucket', 'b'));
    const root = openBlobStore(sw.storageUrl('shared-bucket'));
    await a.put('k.bin', Buffer.from('A'));
    await b.put('k.bin', Buffer.from('B'));
    expect((await a.get('k.bin')).toString()).toBe('A');
    expect((await root.get('b/k.bin')).toString()).toBe('B');
    expect(await a.deletePrefix('')).toBe(1);
    expect((await b.get('k.bin')).toString()).toBe('B');
    expect(a.url).toBe(`s3://shared-bucket/a?endpoint=${sw.endpoint}&region=us-east-1`);
    expect((await openBlobStore(a.url).head('k.bin'))).toBeNull();
    await Promise.all([a.close(), b.close(), root.close()]);
  });

  it('aborts a multipart upload that fails: no object, no parts left behind', async () => {
    const b = new S3BlobStore({ bucket: 'multipart-abort', endpoint: sw.endpoint });
    // The store's client (made by its first request), with its second part upload failing as a dropped connection would.
    await b.head('none');
    const client = (b as unknown as { client: S3Client }).client;
    const send = client.send.bind(client);
    let parts = 0;
    client.send = ((cmd: unknown, ...rest: unknown[]) => {
      if (cmd instanceof UploadPartCommand && ++parts === 2) return Promise.reject(Object.assign(new Error('socket hang up'), { code: 'ECONNRESET' }));
      return (send as (...a: unknown[]) => Promise<unknown>)(cmd, ...rest);
    }) as typeof client.send;
    const file = path.join(dir, 'abort.bin');
    fs.writeFileSync(file, Buffer.alloc(17 * 1024 * 1024, 1));
    const err = await b.putFile('big/abort.bin', file).then(() => null, (e: Error) => e);
    expect(err!.message).toMatch(/UploadPart [1-3]\/3 of "big\/abort\.bin" in bucket "multipart-abort" at http:\/\/127\.0\.0\.1:\d+ failed: .*socket hang up/);
    expect(await b.head('big/abort.bin')).toBeNull();
    const pending = await send(new ListMultipartUploadsCommand({ Bucket: 'multipart-abort' }));
    expect(pending.Uploads ?? []).toEqual([]);
    await b.close();
  });

  it('is really authenticated: wrong keys fail with an error naming the key, bucket and endpoint, not an SDK stack', async () => {
    const wrong = new S3BlobStore({ bucket: 'shared-bucket', endpoint: sw.endpoint, credentials: { accessKeyId: sw.accessKey, secretAccessKey: 'not-the-secret' } });
    const err = await wrong.get('some/key.bin').then(() => null, (e: Error) => e);
    expect(err).toBeInstanceOf(Error);
    expect(err!.message).toContain('shared-bucket');
    expect(err!.message).toContain(sw.endpoint);
    expect(err!.message).toMatch(/SignatureDoesNotMatch|AccessDenied|InvalidAccessKeyId|HTTP 403/);
    expect(err!.message).not.toMatch(/\n\s+at /);
    expect(err!.message).not.toContain('node_modules');
    await wrong.close();
  });

  it('names the endpoint when nothing answers there', async () => {
    const down = new S3BlobStore({ bucket: 'vantage', endpoint: 'http://127.0.0.1:9', credentials: { accessKeyId: 'a', secretAccessKey: 'b' } });
    const err = await down.put('x/y', Buffer.from('1')).then(() => null, (e: Error) => e);
    expect(err!.message).toMatch(/bucket "vantage" at http:\/\/127\.0\.0\.1:9 failed: .*ECONNREFUSED/);
    expect(err!.message.split('\n')).toHaveLength(1);
    await down.close();
  });

  it('refuses to start without credentials, naming the variables', () => {
    const saved = { id: process.env.AWS_ACCESS_KEY_ID, secret: process.env.AWS_SECRET_ACCESS_KEY, profile: process.env.AWS_PROFILE };
    delete process.env.AWS_ACCESS_KEY_ID;
    delete process.env.AWS_SECRET_ACCESS_KEY;
    delete process.env.AWS_PROFILE;
    try {
      expect(() => openBlobStore(sw.storageUrl('vantage'))).toThrow(/AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY/);
    } finally {
      process.env.AWS_ACCESS_KEY_ID = saved.id;
      process.env.AWS_SECRET_ACCESS_KEY = saved.secret;
      if (saved.profile !== undefined) process.env.AWS_PROFILE = saved.profile;
    }
  });
});
