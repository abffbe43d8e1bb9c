/**
 * Datasets in different CRSs drawn together: the second one (the same kind of scene written in UTM 33N) is
 * placed in the first one's frame (UTM 32N) by proj4 + the affine fitted on its box, as the viewer places it,
 * so its points land where their exact reprojection projects; viewpoints cover its footprint in the frame.
 */
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { PanoramaRenderer, idLookup } from '../src/index.ts';
import { framePlacements } from '../src/frame.ts';
import { projectPoint } from '../src/projection.ts';
import { ORIGIN, makeStore, type Fixture } from './fixture.ts';

let fx: Fixture;
let renderer: PanoramaRenderer;
beforeAll(async () => {
  fx = await makeStore(20_000, [[0, 0], [70, 0]], [32632, 32633]);
  renderer = new PanoramaRenderer(fx.store, { workers: 2 });
}, 120_000);
afterAll(async () => { await renderer?.close(); fx?.cleanup(); });

describe('datasets in two CRSs', () => {
  it('places the UTM 33N dataset in the UTM 32N frame: its points land where their exact reprojection projects', async () => {
    expect(fx.datasets[1].meta.crs.epsg).toBe(32633);
    const [, placed] = framePlacements(fx.datasets);
    expect(placed).not.toBeNull();
    expect(placed!.errorM).toBeLessThan(0.001); // a 60 m box: the affine is exact to well under a millimetre
    const position: [number, number, number] = [ORIGIN[0] + 40, ORIGIN[1] + 2, ORIGIN[2] + 1.7];
    const r = await renderer.render({
      projection: 'equirect', width: 1024, height: 512, position, heading: 90, ipd: 0.064, datasets: fx.datasets,
      style: { style: 'rgb', ramp: 'viridis', hidden: [] }, shape: 'square', size: 1e-6, edl: null, budget: 1e7, background: [0, 0, 0],
    });
    const W = r.view.width;
    let found = 0, checked = 0;
    for (const b of r.batches.filter((x) => x.dataset === 'b')) {
      for (let i = 0; i < b.count; i += 97) {
        const p = await renderer.point(fx.datasets[1], b.node, i);
        const [pr] = projectPoint(r.view, placed!.exact(p.position));
        const px = Math.floor(pr.x), py = Math.floor(pr.y);
        checked++;
        let at = -1;
        for (let dy = -1; dy <= 1 && at < 0; dy++) for (let dx = -1; dx <= 1 && at < 0; dx++) {
          const q = (py + dy) * W + ((px + dx + W) % W);
          if (r.id[q] === b.idBase + i + 1) at = q;
        }
        if (at >= 0) {
          found++;
          expect(Math.abs(r.depth[at] - pr.depth)).toBeLessThan(1e-3 * pr.depth + 2e-3);
          expect(idLookup(r.batches, r.id[at])).toEqual({ dataset: 'b', node: b.node, index: i });
        } else expect(r.depth[py * W + px]).toBeLessThanOrEqual(pr.depth * (1 + 1e-5) + 2e-3); // a nearer point won
      }
    }
    expect(checked).toBeGreaterThan(20);
    expect(found).toBeGreaterThan(checked / 4);
  }, 60_000);

  it('viewpoints span both datasets in the frame', async () => {
    const vps = await renderer.viewpoints(fx.datasets, { spacing: 20 });
    expect(vps.some((v) => v.position[0] > ORIGIN[0] + 50)).toBe(true); // over b (40..100 m east in the frame)
    expect(vps.some((v) => v.position[0] < ORIGIN[0])).toBe(true);
    for (const v of vps) expect(v.ground).toBeCloseTo(ORIGIN[2], 1);
  }, 60_000);
});
