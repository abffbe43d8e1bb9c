/**
 * A folder as a BlobStore: the embedded default (the store folder itself). Keys are relative file paths.
 * Writes go to a temporary name in the target folder and are renamed into place, so a reader (or a crash)
 * never sees half an object; ranges are positioned reads on a file descriptor (no whole-file read).
 */
import { randomBytes } from 'node:crypto';
import fs from 'node:fs';
import path from 'node:path';
import { pathToFileURL } from 'node:url';
import { checkKey, checkPrefix } from './keys.ts';
import { BlobNotFoundError, type BlobListing, type BlobStore } from './types.ts';

/** Temporary names: `.<name>.tmp-<hex>`, skipped by list() (a crashed writer's leftovers are not objects). */
const TEMP = /^\..*\.tmp-[0-9a-f]{12}$/;
const tempName = (file: string): string => path.join(path.dirname(file), `.${path.basename(file)}.tmp-${randomBytes(6).toString('hex')}`);

const isMissing = (e: unknown): boolean => {
  const code = (e as NodeJS.ErrnoException)?.code;
  return code === 'ENOENT' || code === 'ENOTDIR' || code === 'EISDIR';
};

export class LocalBlobStore implements BlobStore {
  readonly kind = 'file' as const;
  readonly url: string;
  readonly folder: string;

  constructor(folder: string) {
    this.folder = path.resolve(folder);
    this.url = pathToFileURL(this.folder).href;
  }

  /** The local file of a key (callers that need a path, e.g. the tile server's fd fast path). */
  file(key: string): string {
    return path.join(this.folder, ...checkKey(key).split('/'));
  }

  async get(key: string): Promise<Buffer> {
    try {
      return await fs.promises.readFile(this.file(key));
    } catch (e) {
      if (isMissing(e)) throw new BlobNotFoundError(key, this.url);
      throw e;
    }
  }

  async getRange(key: string, offset: number, length: number): Promise<Buffer> {
    checkRange(key, offset, length);
    let fh: fs.promises.FileHandle;
    try {
      fh = await fs.promises.open(this.file(key), 'r');
    } catch (e) {
      if (isMissing(e)) throw new BlobNotFoundError(key, this.url);
      throw e;
    }
    try {
      const out = Buffer.allocUnsafe(length);
      let got = 0;
      while (got < length) {
        const { bytesRead } = await fh.read(out, got, length - got, offset + got);
        if (bytesRead === 0) break;
        got += bytesRead;
      }
      if (got < length) throw new Error(`storage: "${key}" in ${this.url} has ${offset + got} bytes; asked for ${length} bytes at offset ${offset}`);
      return out;
    } finally {
      await fh.close();
    }
  }

  async put(key: string, body: Uint8Array): Promise<void> {
    const file = this.file(key);
    await this.place(file, (tmp) => fs.promises.writeFile(tmp, body));
  }

  async putFile(key: string, file: string): Promise<void> {
    const target = this.file(key);
    await this.place(target, (tmp) => fs.promises.copyFile(file, tmp));
  }

  async getFile(key: string, file: string): Promise<void> {
    const source = this.file(key);
    await fs.promises.mkdir(path.dirname(path.resolve(file)), { recursive: true });
    const tmp = tempName(path.resolve(file));
    try {
      await fs.promises.copyFile(source, tmp);
      await fs.promises.rename(tmp, file);
    } catch (e) {
      await fs.promises.rm(tmp, { force: true });
      if (isMissing(e) && !fs.existsSync(source)) throw new BlobNotFoundError(key, this.url);
      throw e;
    }
  }

  async head(key: string): Promise<{ size: number } | null> {
    try {
      const st = await fs.promises.stat(this.file(key));
      return st.isFile() ? { size: st.size } : null;
    } catch (e) {
      if (isMissing(e)) return null;
      throw e;
    }
  }

  async *list(prefix: string): AsyncIterable<BlobListing> {
    checkPrefix(prefix);
    // Walk only the folder the prefix names (`datasets/ab` walks `datasets/`), in S3's order (sorted keys).
    const base = prefix.includes('/') ? prefix.slice(0, prefix.lastIndexOf('/')) : '';
    const found: BlobListing[] = [];
    const walk = async (rel: string): Promise<void> => {
      let entries: fs.Dirent[];
      try {
        entries = await fs.promises.readdir(rel ? path.join(this.folder, ...rel.split('/')) : this.folder, { withFileTypes: true });
      } catch (e) {
        if (isMissing(e)) return;
        throw e;
      }
      for (const ent of entries) {
        const key = rel ? `${rel}/${ent.name}` : ent.name;
        if (ent.isDirectory()) {
          if ((key + '/').startsWith(prefix) || prefix.startsWith(key + '/')) await walk(key);
        } else if (ent.isFile() && !TEMP.test(ent.name) && key.startsWith(prefix)) {
          const st = await fs.promises.stat(path.join(this.folder, ...key.split('/')));
          found.push({ key, size: st.size, modified: st.mtimeMs });
        }
      }
    };
    await walk(base);
    found.sort((a, b) => (a.key < b.key ? -1 : a.key > b.key ? 1 : 0));
    yield* found;
  }

  async delete(key: string): Promise<void> {
    const file = this.file(key);
    await fs.promises.rm(file, { force: true });
    await this.prune(path.dirname(file));
  }

  async deletePrefix(prefix: string): Promise<number> {
    const keys: string[] = [];
    for await (const o of this.list(prefix)) keys.push(o.key);
    for (const key of keys) await fs.promises.rm(this.file(key), { force: true });
    const dirs = new Set(keys.map((k) => path.dirname(this.file(k))));
    for (const d of [...dirs].sort((a, b) => b.length - a.length)) await this.prune(d);
    return keys.length;
  }

  async close(): Promise<void> {}

  /** Writes through a temporary name in the target's folder, then renames (atomic on one file system). */
  private async place(file: string, write: (tmp: string) => Promise<void>): Promise<void> {
    await fs.promises.mkdir(path.dirname(file), { recursive: true });
    const tmp = tempName(file);
    try {
      await write(tmp);
      await fs.promises.rename(tmp, file);
    } catch (e) {
      await fs.promises.rm(tmp, { force: true });
      throw e;
    }
  }

  /**
   * Removes folders left empty by deletes (a deleted dataset version leaves no empty `<id>@<build>/`), up to
   * but never including a top-level folder (`datasets/`, `layers/`: the store's layout, which it may expect).
   */
  private async prune(dir: string): Promise<void> {
    while (dir.startsWith(this.folder + path.sep) && path.relative(this.folder, dir).includes(path.sep)) {
      try {
        await fs.promises.rmdir(dir);
      } catch {
        return; // not empty (or already gone): stop
      }
      dir = path.dirname(dir);
    }
  }
}

/** The one check of a range request's arguments (both backends). */
export function checkRange(key: string, offset: number, length: number): void {
  if (!Number.isSafeInteger(offset) || offset < 0) throw new Error(`storage: range offset ${offset} of "${key}" is not a non-negative integer`);
  if (!Number.isSafeInteger(length) || length < 0) throw new Error(`storage: range length ${length} of "${key}" is not a non-negative integer`);
}
