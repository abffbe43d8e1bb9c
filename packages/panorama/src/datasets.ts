/**
 * The datasets of a render, opened: one DatasetSource per dataset version and set of layer versions (kept
 * open between renders; a new version replaces the old, whose files are closed), the node tree by key, and
 * (frame.ts places them in the first one's CRS).
 */
import { DatasetSource } from '@vantage/export/source';
import type { NodeRecord, Store } from '@vantage/store';
import type { DatasetHandle } from './cache.ts';
import type { PanoramaDataset } from './types.ts';

interface Open { handle: Promise<DatasetHandle>; version: string }

export class DatasetHandles {
  private open = new Map<string, Open>(); // by dataset id

  constructor(private readonly store: Store) {}

  /** The handle of a dataset version with its layers (opening it, or reopening after a change of version). */
  get(d: PanoramaDataset): Promise<DatasetHandle> {
    const version = `${d.meta.dir}|${d.layers.map((l) => `${l.name}@${l.version}`).sort().join(',')}`;
    const cur = this.open.get(d.meta.id);
    if (cur && cur.version === version) return cur.handle;
    if (cur) void cur.handle.then((h) => h.source.close(), () => {});
    const handle = (async (): Promise<DatasetHandle> => {
      const source = await DatasetSource.open(this.store, d.meta, d.layers);
      const nodes = new Map<string, NodeRecord>(source.nodes.map((n: NodeRecord) => [n.key, n]));
      const red = d.meta.dimensions.find((x) => x.name === 'red');
      const layerFiles = new Map(source.files.layers.map((l) => [l.meta.name, { meta: l.meta, file: l.file, records: new Map(l.records.map((r) => [r.key, r])) }]));
      return { meta: d.meta, source, nodes, rgbShift: (red?.max ?? 65535) > 255 ? 8 : 0, layerVersions: new Map(d.layers.map((l) => [l.name, l.version])), layerFiles };
    })();
    handle.catch(() => { if (this.open.get(d.meta.id)?.handle === handle) this.open.delete(d.meta.id); });
    this.open.set(d.meta.id, { handle, version });
    return handle;
  }

  async close(): Promise<void> {
    const all = [...this.open.values()];
    this.open.clear();
    await Promise.allSettled(all.map(async (o) => (await o.handle).source.close()));
  }
}
