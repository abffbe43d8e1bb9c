// H2's wall-clock measurement (not a test; H6's tests/bench/panorama.bench.ts is the recorded one): cold, then warm
// renders at new headings and positions.  BUDGET=4000000 node --import tsx packages/panorama/test/measure-wall.ts <store> [dataset…]
import { Store } from '@vantage/store';
import { PanoramaRenderer, type RenderRequest } from '../src/index.ts';

const [storeDir, ...ids] = process.argv.slice(2);
const store = Store.open(storeDir, { create: false });
const metas = (ids.length ? ids : store.listDatasets().map((d) => d.id)).map((id) => store.getDataset(id)!);
const datasets = metas.map((meta) => ({ meta, layers: store.listLayers(meta.id) }));
const m = metas[0];
const budget = Number(process.env.BUDGET ?? 4_000_000);
const cx = (m.min[0] + m.max[0]) / 2, cy = (m.min[1] + m.max[1]) / 2;
const r = new PanoramaRenderer(store, { workers: 2 });
const vp = await r.viewpoints(datasets, { at: [cx, cy] });
console.log('viewpoint', vp[0]);
const req = (over: Partial<RenderRequest>): RenderRequest => ({
  projection: 'ods', width: 2360, height: 3200, position: vp[0].position, heading: 0, ipd: 0.064, datasets,
  style: { style: (process.env.STYLE as any) ?? 'rgb', ramp: 'viridis', hidden: [] }, shape: 'round', size: 1, edl: { strength: 1, radius: 1.4 },
  budget, background: [0, 0, 0], ...over,
});
const show = (what: string, x: Awaited<ReturnType<PanoramaRenderer['render']>>, wall: number) =>
  console.log(what.padEnd(28), `wall ${wall.toFixed(3)} s`, `points ${x.stats.points}`, `nodes ${x.stats.nodes}`, `loaded ${x.stats.loadedNodes}`,
    Object.entries(x.stats.seconds).map(([k, v]) => `${k} ${v.toFixed(3)}`).join(' '));
for (const [what, over] of [
  ['cold ods', {}], ['warm ods heading 90', { heading: 90 }], ['warm ods heading 180', { heading: 180 }],
  ['ods moved 5 m', { position: [vp[0].position[0] + 5, vp[0].position[1], vp[0].position[2]] as [number, number, number] }],
  ['equirect 4096x2048', { projection: 'equirect' as const, width: 4096, height: 2048 }],
  ['equirect 4096x2048 warm', { projection: 'equirect' as const, width: 4096, height: 2048, heading: 45 }],
] as [string, Partial<RenderRequest>][]) {
  const t = performance.now(), c = process.cpuUsage();
  const x = await r.render(req(over));
  const u = process.cpuUsage(c);
  show(what, x, (performance.now() - t) / 1000);
  console.log(''.padEnd(28), `CPU of the process (all threads) ${((u.user + u.system) / 1e6).toFixed(3)} s`);
}
console.log('cache MiB', (r.cache.bytes / 2 ** 20).toFixed(1), 'nodes', r.cache.size);
await r.close();
store.close();
