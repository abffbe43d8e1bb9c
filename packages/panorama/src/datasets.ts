/**
 * The datasets of a render, opened: one DatasetSource per dataset version and set of layer versions (kept
 * open between renders; a new version replaces the old, whose files are closed), the node tree by key, and
 * the check that they share the first dataset's frame.
 */
import { DatasetSource } from '@vantage/export/source';
import type { NodeRecord, Store } from '@vantage/store';
import type { DatasetHandle } from './cache.ts';
import { PanoramaInputError, type PanoramaDataset } from './types.ts';

const crsName = (c: { epsg?: number; wkt?: string }): string => (c.epsg ? `EPSG:${c.epsg}` : c.wkt ? `the WKT CRS "${c.wkt.slice(0, 40)}…"` : 'no CRS');
const sameCrs = (a: { epsg?: number; wkt?: string }, b: { epsg?: number; wkt?: string }): boolean =>
  a.epsg || b.epsg ? a.epsg === b.epsg : (a.wkt ?? '') === (b.wkt ?? '');

/**
 * The frame of a render is the first dataset's CRS. A dataset in another CRS is refused: placing it would take
 * proj4 and the affine fit of apps/web/src/core/placement.ts, which has no framework-free home yet.
 */
export function checkFrame(datasets: readonly PanoramaDataset[]): void {
  if (!datasets.length) throw new PanoramaInputError('datasets', 'no dataset to draw');
  const first = datasets[0].meta;
  for (const d of datasets.slice(1)) {
    if (!sameCrs(first.crs, d.meta.crs)) {
      throw new PanoramaInputError('datasets', `dataset "${d.meta.id}" is in ${crsName(d.meta.crs)}, the panorama's frame (dataset "${first.id}") in ${crsName(first.crs)}: datasets in different CRSs cannot be drawn together yet`);
    }
  }
}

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
