/**
 * The change regions a view outlines: a layer's, for every dataset of the scene that has a layer of that
 * name, each fetched once per layer version (`…/layers/{layer}/regions`), draped at the height of that
 * dataset's points loaded so far (redraped as more load) and placed as the dataset is (its placement matrix:
 * shifted, or reprojected into the workspace frame).
 */
import * as THREE from 'three';
import { getRegions } from '../api.ts';
import { HeightGrid, regionOutlines, transformPoint, type RegionOutline } from '../core/index.ts';
import type { PointCloud } from './pointcloud.ts';
import { RegionOutlines } from './regions.ts';
import type { SceneDataset } from './scene.ts';

/** One dataset's outlines: its layer (layer@version), the regions, the loaded-node count they were draped over. */
interface Entry { d: SceneDataset; key: string; list: RegionOutline[]; drapedAt: number; outlines: RegionOutlines; error: string | null }

export class RegionsView {
  /** Every dataset's outlines (one child group per dataset), in the overlay. */
  readonly group = new THREE.Group();
  private readonly entries = new Map<string, Entry>();
  private error: string | null = null;

  constructor(private readonly invalidate: () => void) { this.group.matrixAutoUpdate = false; }

  /** Outline the change regions of layer `name` of every dataset that has it (null: none). */
  show(name: string | null, datasets: readonly SceneDataset[]): void {
    const wanted = new Map<string, string>();
    for (const d of datasets) {
      const layer = name ? d.info.layers?.find((l) => l.name === name) : undefined;
      if (layer) wanted.set(d.id, `${layer.name}@${layer.version}`);
    }
    this.error = name && !wanted.size ? `no layer "${name}"` : null;
    for (const [id, e] of this.entries) if (wanted.get(id) !== e.key || !datasets.includes(e.d)) this.drop(id);
    for (const d of datasets) {
      const key = wanted.get(d.id);
      if (!key || this.entries.has(d.id)) continue;
      const e: Entry = { d, key, list: [], drapedAt: -1, outlines: new RegionOutlines(), error: null };
      this.entries.set(d.id, e);
      this.group.add(e.outlines.group);
      getRegions(d.info.layers!.find((l) => l.name === name)!).then((fc) => {
        if (this.entries.get(d.id) !== e) return;
        e.list = regionOutlines(fc);
        this.drape(e);
      }).catch((err: unknown) => {
        if (this.entries.get(d.id) === e) e.error = `${d.id}: ${String((err as Error)?.message ?? err)}`;
      });
    }
    this.invalidate();
  }

  clear(): void { for (const id of [...this.entries.keys()]) this.drop(id); this.error = null; }

  private drop(id: string): void {
    const e = this.entries.get(id);
    if (!e) return;
    e.outlines.clear();
    this.group.remove(e.outlines.group);
    this.entries.delete(id);
  }

  /** Each frame: outlines without z follow their surface as it loads (once loading settles); a hidden dataset's hide. */
  follow(): void {
    for (const e of this.entries.values()) {
      const shown = e.d.member.visible;
      if (e.outlines.group.visible !== shown) { e.outlines.group.visible = shown; this.invalidate(); }
      if (e.list.length && e.d.cloud.settled && e.d.cloud.loadedCount !== e.drapedAt) this.drape(e);
    }
  }

  /** (Re)draw a dataset's outlines at the height of its points loaded now (vertices without z), placed as the dataset is. */
  private drape(e: Entry): void {
    if (!e.list.length) return;
    const c: PointCloud = e.d.cloud, i = c.info;
    e.drapedAt = c.loadedCount;
    const grid = new HeightGrid([i.min[0], i.min[1]], [i.max[0], i.max[1]]);
    for (const n of c.nodes.values()) {
      const d = n.data;
      if (!d) continue;
      const cls = d.attrs.classification as unknown as ArrayLike<number> | undefined;
      for (let k = 0; k < d.count; k++) {
        if (cls && (cls[k] === 7 || cls[k] === 18)) continue; // noise would lift an outline into the air
        grid.add(d.positions[3 * k] + n.centre[0], d.positions[3 * k + 1] + n.centre[1], d.positions[3 * k + 2] + n.centre[2]);
      }
    }
    const mid = (i.min[2] + i.max[2]) / 2, o = c.origin, m = e.d.placement.matrix;
    e.outlines.set(e.list, (p) => transformPoint(m, [p[0] - o[0], p[1] - o[1], p[2] - o[2]]), (x, y) => grid.at(x, y, mid));
    this.invalidate();
  }

  /** Vertices drawn, over every dataset. */
  get vertices(): number { let n = 0; for (const e of this.entries.values()) n += e.outlines.vertices; return n; }

  /** What the outlines show (for the panel and the test hook): layer@version (per dataset when several), regions, vertices, errors. */
  stats(): { layer: string | null; regions: number; vertices: number; error: string | null; datasets: string[] } {
    const list = [...this.entries.values()];
    const errors = [this.error, ...list.map((e) => e.error)].filter((x): x is string => !!x);
    return {
      layer: list.length ? [...new Set(list.map((e) => e.key))].join(', ') : null,
      regions: list.reduce((a, e) => a + e.list.length, 0), vertices: this.vertices,
      error: errors.length ? errors.join('; ') : null, datasets: list.filter((e) => e.outlines.vertices > 0).map((e) => e.d.id),
    };
  }
}
