/**
 * The change regions a view outlines: which layer's (of the first dataset), fetched once per layer version
 * (`…/layers/{layer}/regions`), draped at the height of the points loaded so far and redraped as more load.
 */
import { getRegions, type Vec3 } from '../api.ts';
import { HeightGrid, regionOutlines, type RegionOutline } from '../core/regions.ts';
import type { PointCloud } from './pointcloud.ts';
import { RegionOutlines } from './regions.ts';

export class RegionsView {
  readonly outlines = new RegionOutlines();
  /** The regions shown (layer@version), their outlines, and the loaded-node count they were draped over. */
  private key: string | null = null;
  private list: RegionOutline[] = [];
  private drapedAt = -1;
  error: string | null = null;

  constructor(private readonly invalidate: () => void) {}

  /** Outline the change regions of a layer of `cloud` (null: none). */
  show(name: string | null, cloud: PointCloud | undefined, origin: () => Vec3): void {
    const layer = name ? cloud?.info.layers?.find((l) => l.name === name) : undefined;
    const key = layer ? `${layer.name}@${layer.version}` : null;
    if (key === this.key) return;
    this.key = key;
    this.list = [];
    this.outlines.clear();
    this.error = name && !layer ? `no layer "${name}"` : null;
    this.invalidate();
    if (!layer || !cloud) return;
    getRegions(layer).then((fc) => {
      if (this.key !== key) return;
      this.list = regionOutlines(fc);
      this.drapedAt = -1;
      this.drape(cloud, origin());
    }).catch((e: unknown) => {
      if (this.key === key) this.error = String((e as Error)?.message ?? e);
    });
  }

  clear(): void { this.key = null; this.list = []; this.outlines.clear(); }

  /** Outlines without z follow the surface as more of it loads: redraped once loading settles. */
  follow(cloud: PointCloud | undefined, origin: Vec3): void {
    if (this.list.length && cloud?.settled && cloud.loadedCount !== this.drapedAt) this.drape(cloud, origin);
  }

  /** (Re)draw the outlines at the height of the points loaded now (vertices without z). */
  private drape(c: PointCloud, origin: Vec3): void {
    if (!this.list.length) return;
    this.drapedAt = c.loadedCount;
    const i = c.info;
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
    const mid = (i.min[2] + i.max[2]) / 2;
    this.outlines.set(this.list, origin, (x, y) => grid.at(x, y, mid));
    this.invalidate();
  }

  /** What the outlines show (for the panel and the test hook). */
  stats(): { layer: string | null; regions: number; vertices: number; error: string | null } {
    return { layer: this.key, regions: this.list.length, vertices: this.outlines.vertices, error: this.error };
  }
}
