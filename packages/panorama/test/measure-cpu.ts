// H2's measurement behind DEFAULT_BUDGET (not a test): what the angular criterion wants at a viewpoint over the
// dataset's centre, and the CPU time (not wall: the machine is shared) of selection, colouring and one eye's
// raster, single thread, on cached nodes, per budget.
//   node --import tsx packages/panorama/test/measure-cpu.ts .vantage/bench/panorama/store demo-20m
import { Store } from '@vantage/store';
import { PointRasterizer } from '@vantage/wasm-kernels';
import { PanoramaRenderer } from '../src/index.ts';
import { selectNodes } from '../src/select.ts';
import { pixelAngle } from '../src/projection.ts';
import { colourNode, resolveStyles } from '../src/colour.ts';
const store = Store.open(process.argv[2], { create: false });
const meta = store.getDataset(process.argv[3])!;
const datasets = [{ meta, layers: [] }];
const r = new PanoramaRenderer(store, { workers: 2 });
const [vp] = await r.viewpoints(datasets, { at: [(meta.min[0] + meta.max[0]) / 2, (meta.min[1] + meta.max[1]) / 2] });
const cpu = () => { const u = process.cpuUsage(); return (u.user + u.system) / 1e6; };
const view = { projection: 'ods' as const, width: 2360, height: 3200, position: vp.position, heading: 0, ipd: 0.064 };
const h = await (r as any).handles.get(datasets[0]);
const k = await PointRasterizer.create();
for (const f of [1, 2]) {
  const s = selectNodes([{ nodes: h.nodes }], { position: vp.position, pixelAngle: pixelAngle(view), budget: Infinity, factor: f });
  console.log(`want at ${f} px between points: ${s.points} points, ${s.nodes.length} nodes`);
}
for (const budget of [1e6, 2e6, 4e6, 8e6]) {
  let c = cpu();
  const sel = selectNodes([{ nodes: h.nodes }], { position: vp.position, pixelAngle: pixelAngle(view), budget });
  const tSel = cpu() - c;
  const data = await Promise.all(sel.nodes.map((s) => r.cache.node(h, s.node).then((x) => x.data)));
  const [st] = resolveStyles({ style: 'rgb', ramp: 'viridis', hidden: [] }, [h], () => undefined, [meta.min[2], meta.max[2]]);
  c = cpu();
  const colors = data.map((d) => colourNode(st, d));
  const tCol = cpu() - c;
  const out: string[] = [];
  for (const [what, size, edl] of [['size1+edl', 1, { strength: 1, radius: 1.4 }], ['1px no edl', 1e-6, null], ['size1 no edl', 1, null]] as const) {
    c = cpu();
    k.begin({ view, region: { y0: 0, y1: 1600 }, background: [0, 0, 0], shape: 'round', size, edl });
    data.forEach((d, i) => k.draw({ positions: d.positions, colors: colors[i], origin: d.centre, spacing: sel.nodes[i].node.spacing, idBase: 0 }));
    const tDraw = cpu() - c; c = cpu();
    k.finish();
    out.push(`${what}: draw ${tDraw.toFixed(3)} finish ${(cpu() - c).toFixed(3)}`);
  }
  console.log(`budget ${budget} pts ${sel.points} nodes ${sel.nodes.length} select ${tSel.toFixed(4)} colour ${tCol.toFixed(3)} | one eye CPU s: ${out.join(' | ')}`);
}
await r.close();
