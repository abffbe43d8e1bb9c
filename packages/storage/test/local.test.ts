import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { afterAll, describe, expect, it } from 'vitest';
import { LocalBlobStore } from '@vantage/storage';
import { blobStoreContract } from './contract.ts';

const dirs: string[] = [];
afterAll(() => dirs.forEach((d) => fs.rmSync(d, { recursive: true, force: true })));
const fresh = () => {
  const d = fs.mkdtempSync(path.join(os.tmpdir(), 'blob-local-'));
  dirs.push(d);
  return d;
};

blobStoreContract('LocalBlobStore', async () => new LocalBlobStore(fresh()));

describe('LocalBlobStore specifics', () => {
  it('keeps keys as files under its folder, its url a file: URL', async () => {
    const d = fresh();
    const b = new LocalBlobStore(d);
    await b.put('datasets/x@1/nodes.bin', Buffer.from('abc'));
    expect(fs.readFileSync(path.join(d, 'datasets', 'x@1', 'nodes.bin'), 'utf8')).toBe('abc');
    expect(b.url).toBe(`file://${d}`);
    expect(b.file('datasets/x@1/nodes.bin')).toBe(path.join(d, 'datasets/x@1/nodes.bin'));
  });

  it('does not list a writer\'s temporary files, and prunes emptied folders below the top level', async () => {
    const d = fresh();
    const b = new LocalBlobStore(d);
    fs.mkdirSync(path.join(d, 'datasets/y@2'), { recursive: true });
    fs.writeFileSync(path.join(d, 'datasets/y@2/.nodes.bin.tmp-0123456789ab'), 'half');
    await b.put('datasets/y@2/meta.json', Buffer.from('{}'));
    const keys: string[] = [];
    for await (const o of b.list('datasets/')) keys.push(o.key);
    expect(keys).toEqual(['datasets/y@2/meta.json']);
    fs.rmSync(path.join(d, 'datasets/y@2/.nodes.bin.tmp-0123456789ab'));
    expect(await b.deletePrefix('datasets/y@2/')).toBe(1);
    expect(fs.existsSync(path.join(d, 'datasets/y@2'))).toBe(false);
    expect(fs.existsSync(path.join(d, 'datasets'))).toBe(true);
  });

  it('never leaves a partial object when a write fails', async () => {
    const d = fresh();
    const b = new LocalBlobStore(d);
    await b.put('k/obj', Buffer.from('old'));
    await expect(b.putFile('k/obj', path.join(d, 'no-such-source'))).rejects.toThrow(/no-such-source/);
    expect((await b.get('k/obj')).toString()).toBe('old');
    expect(fs.readdirSync(path.join(d, 'k'))).toEqual(['obj']);
  });
});
