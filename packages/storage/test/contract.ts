/**
 * The BlobStore contract, run against every backend (LocalBlobStore, S3BlobStore on a real SeaweedFS): each
 * backend must answer every case the same way, which is what lets the store switch backends by configuration.
 */
import { createHash, randomBytes } from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { BlobNotFoundError, type BlobListing, type BlobStore } from '@vantage/storage';

const collect = async (it: AsyncIterable<BlobListing>) => {
  const out: BlobListing[] = [];
  for await (const o of it) out.push(o);
  return out;
};

/** `open` gets a fresh, empty store (its own bucket or folder) whose list pages hold 3 keys where paging exists. */
export function blobStoreContract(name: string, open: () => Promise<BlobStore>): void {
  describe(`BlobStore contract: ${name}`, () => {
    let b: BlobStore;
    let tmp: string;
    beforeAll(async () => {
      b = await open();
      tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'blob-contract-'));
    });
    afterAll(async () => {
      await b?.close();
      fs.rmSync(tmp, { recursive: true, force: true });
    });

    it('puts and gets whole objects, ranges and sizes', async () => {
      const body = randomBytes(50_000);
      await b.put('datasets/a@1/nodes.bin', body);
      expect((await b.get('datasets/a@1/nodes.bin')).equals(body)).toBe(true);
      expect((await b.getRange('datasets/a@1/nodes.bin', 1234, 5000)).equals(body.subarray(1234, 6234))).toBe(true);
      expect((await b.getRange('datasets/a@1/nodes.bin', 49_999, 1)).equals(body.subarray(49_999))).toBe(true);
      expect((await b.getRange('datasets/a@1/nodes.bin', 50_000, 0)).length).toBe(0);
      expect(await b.head('datasets/a@1/nodes.bin')).toEqual({ size: 50_000 });
      await b.put('empty.bin', new Uint8Array(0));
      expect((await b.get('empty.bin')).length).toBe(0);
      expect(await b.head('empty.bin')).toEqual({ size: 0 });
    });

    it('overwrites a key whole', async () => {
      await b.put('over/x', Buffer.from('first version, longer'));
      await b.put('over/x', Buffer.from('second'));
      expect((await b.get('over/x')).toString()).toBe('second');
      expect(await b.head('over/x')).toEqual({ size: 6 });
    });

    it('answers missing keys with BlobNotFoundError / null, and short ranges with an error naming the key', async () => {
      await expect(b.get('missing/key.bin')).rejects.toBeInstanceOf(BlobNotFoundError);
      await expect(b.get('missing/key.bin')).rejects.toThrow(/missing\/key\.bin/);
      await expect(b.getRange('missing/key.bin', 0, 10)).rejects.toBeInstanceOf(BlobNotFoundError);
      await expect(b.getRange('missing/key.bin', 0, 0)).rejects.toBeInstanceOf(BlobNotFoundError);
      await expect(b.getFile('missing/key.bin', path.join(tmp, 'nope'))).rejects.toBeInstanceOf(BlobNotFoundError);
      expect(fs.existsSync(path.join(tmp, 'nope'))).toBe(false);
      expect(await b.head('missing/key.bin')).toBeNull();
      await b.put('short.bin', Buffer.alloc(100, 7));
      const short = await b.getRange('short.bin', 90, 20).then(() => null, (e: Error) => e);
      expect(short).toBeInstanceOf(Error);
      expect(short).not.toBeInstanceOf(BlobNotFoundError);
      expect(short!.message).toMatch(/short\.bin/);
      await expect(b.getRange('short.bin', 500, 10)).rejects.toThrow(/short\.bin/);
      await expect(b.getRange('short.bin', -1, 10)).rejects.toThrow(/offset/);
      await expect(b.delete('missing/key.bin')).resolves.toBeUndefined();
    });

    it('refuses keys that are not store-relative paths', async () => {
      for (const key of ['', '/abs', 'a/../b', 'a//b', 'a\\b', './a', 'a/']) {
        await expect(b.put(key, Buffer.from('x')), key).rejects.toThrow(/key/);
      }
    });

    it('lists by prefix in key order, over several pages, with sizes and write times', async () => {
      const keys = Array.from({ length: 8 }, (_, i) => `list/p/k${String(i).padStart(2, '0')}`);
      // Whole seconds: S3 servers give LastModified to the second.
      const before = Math.floor(Date.now() / 1000) * 1000;
      for (const [i, k] of keys.entries()) await b.put(k, Buffer.alloc(i + 1));
      await b.put('list/pq', Buffer.alloc(3));
      await b.put('list/other/z', Buffer.alloc(2));
      const after = Date.now() + 1000;
      const listed = await collect(b.list('list/p/'));
      expect(listed.map(({ key, size }) => ({ key, size }))).toEqual(keys.map((key, i) => ({ key, size: i + 1 })));
      for (const o of listed) expect(o.modified! >= before && o.modified! <= after, `${o.key} modified ${o.modified}`).toBe(true);
      expect((await collect(b.list('list/p'))).map((o) => o.key)).toEqual([...keys, 'list/pq']);
      expect((await collect(b.list('list/'))).map((o) => o.key)).toEqual(['list/other/z', ...keys, 'list/pq']);
      expect(await collect(b.list('list/none/'))).toEqual([]);
      expect((await collect(b.list(''))).map((o) => o.key)).toContain('list/other/z');
    });

    it('deletes a key and a prefix (more keys than a list page)', async () => {
      await b.put('del/one', Buffer.from('1'));
      await b.delete('del/one');
      expect(await b.head('del/one')).toBeNull();
      for (let i = 0; i < 7; i++) await b.put(`del/set/${i}/f.bin`, Buffer.from([i]));
      await b.put('del/settle', Buffer.from('stays'));
      expect(await b.deletePrefix('del/set/')).toBe(7);
      expect((await collect(b.list('del/'))).map(({ key, size }) => ({ key, size }))).toEqual([{ key: 'del/settle', size: 5 }]);
      expect(await b.deletePrefix('del/set/')).toBe(0);
    });

    it('uploads a file larger than 16 MiB whole and downloads it atomically', async () => {
      const src = path.join(tmp, 'big.bin');
      const size = 17 * 1024 * 1024 + 12_345;
      const big = randomBytes(size);
      fs.writeFileSync(src, big);
      await b.putFile('big/file.bin', src);
      expect(await b.head('big/file.bin')).toEqual({ size });
      expect((await b.getRange('big/file.bin', 16 * 1024 * 1024 - 10, 20)).equals(big.subarray(16 * 1024 * 1024 - 10, 16 * 1024 * 1024 + 10))).toBe(true);
      const dst = path.join(tmp, 'out', 'deep', 'big.bin');
      await b.getFile('big/file.bin', dst);
      const sha = (x: Buffer) => createHash('sha256').update(x).digest('hex');
      expect(sha(fs.readFileSync(dst))).toBe(sha(big));
      expect(fs.readdirSync(path.dirname(dst))).toEqual(['big.bin']); // no temporary left beside it
      const small = path.join(tmp, 'small.txt');
      fs.writeFileSync(small, 'small file');
      await b.putFile('big/small.txt', small);
      expect((await b.get('big/small.txt')).toString()).toBe('small file');
      expect((await collect(b.list('big/'))).map((o) => o.key)).toEqual(['big/file.bin', 'big/small.txt']);
    }, 90_000);
  });
}
