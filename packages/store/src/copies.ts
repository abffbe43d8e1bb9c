/**
 * A storage-backed store's local copies: the dataset versions and layer publications whose files are in the
 * store folder (materialised, or published from this host), in the embedded layout (`datasets/<id>@<build>/…`),
 * so the synchronous readers and every path work on them unchanged. Payload reads prefer a local copy over a
 * GET; copies of versions the catalog no longer has are removed.
 */
import fs from 'node:fs';
import path from 'node:path';
import type { BlobStore } from '@vantage/storage';
import { downloadFolder } from './blobs.ts';
import type { DatasetMeta } from './catalog.ts';
import { StoreKeys, type StoreLayout } from './files.ts';
import type { LayerMeta } from './layers.ts';

export class LocalCopies {
  /** Versions (`DatasetMeta.dir`) whose folder is complete here. */
  private readonly versions = new Set<string>();
  /** Layer publication folders complete here. */
  private readonly layers = new Set<string>();
  private readonly inflight = new Map<string, Promise<void>>();

  constructor(private readonly layout: StoreLayout, private readonly storage: BlobStore) {}

  private layerDir(l: LayerMeta): string {
    return this.layout.layer(l.datasetDir, l.name, l.version);
  }

  hasVersion(dir: string): boolean {
    return this.versions.has(dir);
  }

  hasLayer(l: LayerMeta): boolean {
    return this.layers.has(this.layerDir(l));
  }

  addVersion(dir: string): void {
    this.versions.add(dir);
  }

  addLayer(l: LayerMeta): void {
    this.layers.add(this.layerDir(l));
  }

  /** The copies a previous process left (its cleanup kept the current versions' folders). */
  note(datasets: DatasetMeta[], layersOf: (id: string) => LayerMeta[]): void {
    for (const d of datasets) {
      if (!fs.existsSync(this.layout.dataset(d.dir))) continue;
      this.versions.add(d.dir);
      for (const l of layersOf(d.id)) if (fs.existsSync(this.layerDir(l))) this.layers.add(this.layerDir(l));
    }
  }

  /** A version's copy (its layers' included) removed and forgotten. */
  dropVersion(dir: string): void {
    this.versions.delete(dir);
    const folder = this.layout.dataset(dir);
    for (const l of this.layers) if (l.startsWith(folder + path.sep)) this.layers.delete(l);
    fs.rmSync(folder, { recursive: true, force: true });
  }

  dropLayer(l: LayerMeta): void {
    this.layers.delete(this.layerDir(l));
    fs.rmSync(this.layerDir(l), { recursive: true, force: true });
  }

  /**
   * Downloads a version's files and its layers' (each folder through a temporary one renamed into place),
   * once: concurrent calls for the same state share one download. `current()` says afterwards whether the
   * version is still the dataset's (a refresh meanwhile may have dropped it).
   */
  materialize(meta: DatasetMeta, layers: LayerMeta[], current: () => boolean): Promise<void> {
    const key = `${meta.dir}\n${layers.map((l) => `${l.name}@${l.version}`).join(',')}`;
    let p = this.inflight.get(key);
    if (!p) {
      p = this.download(meta, layers, current).finally(() => this.inflight.delete(key));
      this.inflight.set(key, p);
    }
    return p;
  }

  private async download(meta: DatasetMeta, layers: LayerMeta[], current: () => boolean): Promise<void> {
    const dest = this.layout.dataset(meta.dir);
    const work = (what: string): string => this.layout.ingestWork(`materialize-${what}`);
    // The layers come one by one below; the context rasters are read from the storage where they are served
    // (@vantage/rasters), and their index changes: a copy here would be stale.
    if (!fs.existsSync(dest)) await downloadFolder(this.storage, StoreKeys.dataset(meta.dir), work(meta.id), dest, [StoreKeys.layers(meta.dir), StoreKeys.rasters(meta.dir)]);
    for (const l of layers) {
      const ldest = this.layerDir(l);
      if (!fs.existsSync(ldest)) await downloadFolder(this.storage, StoreKeys.layer(l.datasetDir, l.name, l.version), work(`${meta.id}-${l.name}`), ldest);
    }
    if (!current() || !fs.existsSync(dest)) return;
    this.versions.add(meta.dir);
    for (const l of layers) if (fs.existsSync(this.layerDir(l))) this.layers.add(this.layerDir(l));
  }
}
