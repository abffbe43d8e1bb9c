/**
 * The disk cache of encoded panoramas (`<store>/cache/panoramas/`): per content key a sidecar `<key>.json`
 * (what was drawn: datasets and versions, the normalised parameters, the id batches for pick, the render's
 * stats) and one file per layer asked for (`<key>.jpg`, `<key>.webp`, `<key>.png`, `<key>.depth.gz`,
 * `<key>.id.gz`).
 *
 * Every file is written to a temporary name and renamed into place, so a reader (or a restart after a crash)
 * never sees half a file; the sidecar is renamed in before its first layer file, so no layer file exists
 * without the record that says whose data it shows. Bounded: least recently used keys are deleted (all their
 * files) once the total passes `maxBytes`. Use is kept as the sidecar's mtime, so the order survives restarts.
 * In cluster mode this is each server's first tier; shared-cache.ts keeps the same files in object storage.
 */
import fs from 'node:fs';
import path from 'node:path';
import { PANORAMA_EXTS, PANORAMA_KEY_RE } from './params.ts';

export interface PanoramaSidecar {
  key: string;
  /** The datasets drawn, in order, with the versions the picture shows. */
  datasets: { id: string; version: string; layers: string[] }[];
  /** The normalised view parameters (params.ts) the picture was rendered from. */
  params: Record<string, unknown>;
  batches: { dataset: string; node: string; idBase: number; count: number }[];
  stats: unknown;
  width: number;
  height: number;
}

interface Entry { bytes: number; files: Set<string> }

const FILE_RE = /^([0-9a-f]{32})\.(json|jpg|webp|png|depth\.gz|id\.gz)$/;

export class PanoramaDiskCache {
  /** Keys in use order, oldest first (Map order). */
  private entries = new Map<string, Entry>();
  private total = 0;
  private seq = 0;

  constructor(readonly dir: string, readonly maxBytes = 2 * 2 ** 30) {
    fs.mkdirSync(dir, { recursive: true });
    this.scan();
  }

  /** Bytes on disk (sidecars included). */
  get bytes(): number {
    return this.total;
  }

  get size(): number {
    return this.entries.size;
  }

  /** Rebuilds the index from the folder: leftover temporary files and layer files without a sidecar are removed. */
  private scan(): void {
    const found: { key: string; mtime: number }[] = [];
    const byKey = new Map<string, { name: string; bytes: number }[]>();
    for (const name of fs.readdirSync(this.dir)) {
      const m = FILE_RE.exec(name);
      const file = path.join(this.dir, name);
      if (!m) {
        if (name.includes('.tmp-')) fs.rmSync(file, { force: true });
        continue;
      }
      const st = fs.statSync(file);
      let list = byKey.get(m[1]);
      if (!list) byKey.set(m[1], (list = []));
      list.push({ name, bytes: st.size });
      if (m[2] === 'json') found.push({ key: m[1], mtime: st.mtimeMs });
    }
    const withSidecar = new Set(found.map((f) => f.key));
    for (const [key, list] of byKey) {
      if (!withSidecar.has(key)) for (const f of list) fs.rmSync(path.join(this.dir, f.name), { force: true });
    }
    found.sort((a, b) => a.mtime - b.mtime);
    for (const { key } of found) {
      const list = byKey.get(key)!;
      const e: Entry = { bytes: list.reduce((s, f) => s + f.bytes, 0), files: new Set(list.map((f) => f.name)) };
      this.entries.set(key, e);
      this.total += e.bytes;
    }
    this.evict();
  }

  private file(name: string): string {
    return path.join(this.dir, name);
  }

  /** The sidecar of a key, or null when the key is not cached. */
  async sidecar(key: string): Promise<PanoramaSidecar | null> {
    if (!PANORAMA_KEY_RE.test(key) || !this.entries.has(key)) return null;
    try {
      return JSON.parse(await fs.promises.readFile(this.file(`${key}.json`), 'utf8')) as PanoramaSidecar;
    } catch (e) {
      if ((e as NodeJS.ErrnoException).code === 'ENOENT') return this.forget(key), null;
      throw e;
    }
  }

  /** The path of a cached layer file (and marks the key used), or null. */
  path(key: string, ext: string): string | null {
    if (!PANORAMA_KEY_RE.test(key) || !(ext in PANORAMA_EXTS)) return null;
    const e = this.entries.get(key);
    const name = `${key}.${ext}`;
    if (!e?.files.has(name)) return null;
    this.touch(key, e);
    return this.file(name);
  }

  /** The bytes of a cached layer file, or null (evicted meanwhile included). */
  async read(key: string, ext: string): Promise<Buffer | null> {
    const p = this.path(key, ext);
    if (!p) return null;
    try {
      return await fs.promises.readFile(p);
    } catch (e) {
      if ((e as NodeJS.ErrnoException).code === 'ENOENT') return this.forget(key), null;
      throw e;
    }
  }

  /** Stores a layer file of a key (its sidecar first, when the key is new). Atomic: tmp + rename. */
  async put(key: string, ext: string, bytes: Uint8Array, sidecar: PanoramaSidecar): Promise<void> {
    if (!PANORAMA_KEY_RE.test(key) || !(ext in PANORAMA_EXTS)) throw new Error(`panorama cache: bad name ${key}.${ext}`);
    let e = this.entries.get(key);
    if (!e) {
      const side = Buffer.from(JSON.stringify(sidecar));
      await this.writeAtomic(`${key}.json`, side);
      e = this.entries.get(key) ?? { bytes: 0, files: new Set() };
      this.entries.set(key, e);
      if (!e.files.has(`${key}.json`)) this.add(e, `${key}.json`, side.length);
    }
    const name = `${key}.${ext}`;
    if (!e.files.has(name)) {
      await this.writeAtomic(name, bytes);
      if (this.entries.get(key) !== e) { // evicted while writing: the file must not outlive its sidecar
        await fs.promises.rm(this.file(name), { force: true });
        return;
      }
      this.add(e, name, bytes.length);
    }
    this.touch(key, e);
    this.evict();
  }

  private add(e: Entry, name: string, n: number): void {
    e.files.add(name);
    e.bytes += n;
    this.total += n;
  }

  private async writeAtomic(name: string, bytes: Uint8Array): Promise<void> {
    const tmp = this.file(`${name}.tmp-${process.pid}-${++this.seq}`);
    try {
      await fs.promises.writeFile(tmp, bytes);
      await fs.promises.rename(tmp, this.file(name));
    } catch (err) {
      await fs.promises.rm(tmp, { force: true });
      throw err;
    }
  }

  private touch(key: string, e: Entry): void {
    this.entries.delete(key);
    this.entries.set(key, e);
    const now = new Date();
    fs.utimes(this.file(`${key}.json`), now, now, () => {}); // the use order, for the next start
  }

  /** Drops a key from the index (its files were removed by someone else). */
  private forget(key: string): void {
    const e = this.entries.get(key);
    if (!e) return;
    this.entries.delete(key);
    this.total -= e.bytes;
  }

  /** Deletes least recently used keys until the total fits (the newest key is kept even when alone too big). */
  private evict(): void {
    while (this.total > this.maxBytes && this.entries.size > 1) {
      const [key, e] = this.entries.entries().next().value as [string, Entry];
      this.entries.delete(key);
      this.total -= e.bytes;
      // Layer files first, sidecar last: never a layer file without its sidecar.
      for (const name of [...e.files].sort((a, b) => Number(a.endsWith('.json')) - Number(b.endsWith('.json')))) {
        fs.rmSync(this.file(name), { force: true });
      }
    }
  }
}
