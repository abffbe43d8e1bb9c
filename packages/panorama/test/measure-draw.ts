// H7's CPU measurement of one ODS eye's raster on cached nodes (not a test): the batches the renderer makes
// (with and without per-point spacing codes), min CPU seconds of REPEAT runs on the main thread (the pool idle).
//   [Z=<eye z>] [WASM=<raster.wasm>] [LEVELS=0,1] [JPEG=<prefix>: PNGs of the eye] node --import tsx packages/panorama/test/measure-draw.ts .vantage/bench/panorama/store demo-20m
import { Store } from '@vantage/store';
import { PointRasterizer } from '@vantage/wasm-kernels';
import { PanoramaRenderer } from '../src/index.ts';
import { selectNodes } from '../src/select.ts';
import { pixelAngle } from '../src/projection.ts';
import { colourNode, resolveStyles } from '../src/colour.ts';
import { spacingTable } from '../src/levels.ts';
const store = Store.open(process.argv[2], { create: false });
const meta = store.getDataset(process.argv[3])!;
const datasets = [{ meta, layers: [] }];
const r = new PanoramaRenderer(store, { workers: 2 });
const [vp] = await r.viewpoints(datasets, { at: [(meta.min[0] + meta.max[0]) / 2, (meta.min[1] + meta.max[1]) / 2] });
if (process.env.Z) vp.position[2] = Number(process.env.Z);
const cpu = () => { const u = process.cpuUsage(); return (u.user + u.system) / 1e6; };
const view = { projection: 'ods' as const, width: 2360, height: 3200, position: vp.position, heading: 0, ipd: 0.064 };
const h = await (r as any).handles.get(datasets[0]);
const k = await PointRasterizer.create(process.env.WASM ? { url: process.env.WASM } : {});
const budget = Number(process.env.BUDGET ?? 4e6), repeat = Number(process.env.REPEAT ?? 5);
const sel = selectNodes([{ nodes: h.nodes }], { position: vp.position, pixelAngle: pixelAngle(view), budget });
const data = await Promise.all(sel.nodes.map((s) => r.cache.node(h, s.node).then((x) => x.data)));
const [st] = resolveStyles({ style: 'rgb', ramp: 'viridis', hidden: [] }, [h], () => undefined, [meta.min[2], meta.max[2]]);
const colors = data.map((d) => colourNode(st, d));
const drawn = new Map(sel.nodes.map((s, i) => [s.node.key, data[i]]));
const tables = sel.nodes.map((s, i) => (data[i].codes ? spacingTable(h.nodes, s.node, drawn, (k) => drawn.get(k)?.codeCounts) : undefined));
for (const f of [1, 2]) {
  const w = selectNodes([{ nodes: h.nodes }], { position: vp.position, pixelAngle: pixelAngle(view), budget: Infinity, factor: f });
  console.log(`the angular criterion at ${f} px between points wants ${w.points} points, ${w.nodes.length} nodes`);
}
console.log(`budget ${budget}: ${sel.points} points, ${sel.nodes.length} nodes`);
for (const levels of (process.env.LEVELS ?? '0,1').split(',').map(Number)) {
  for (const [what, size, edl] of [['size1+edl', 1, { strength: 1, radius: 1.4 }], ['1px no edl', 1e-6, null]] as const) {
    let best = [Infinity, Infinity];
    for (let rep = 0; rep < repeat; rep++) {
      let c = cpu();
      k.begin({ view, region: { y0: 0, y1: 1600 }, background: [0, 0, 0], shape: 'round', size, edl, maxSplat: Number(process.env.MAXSPLAT ?? 32) });
      let idBase = 0;
      data.forEach((d, i) => {
        const t = levels ? tables[i] : undefined;
        k.draw({ positions: d.positions, colors: colors[i], origin: d.centre, spacing: sel.nodes[i].node.spacing, idBase, sizes: t && { codes: d.codes!, spacings: t } });
        idBase += d.count;
      });
      const tDraw = cpu() - c; c = cpu();
      k.finish();
      best = [Math.min(best[0], tDraw), Math.min(best[1], cpu() - c)];
    }
    console.log(`levels ${levels} ${what}: draw ${best[0].toFixed(3)} finish ${best[1].toFixed(3)} CPU s (min of ${repeat})`);
  }
}
await r.close();
if (process.env.JPEG) {
  const sharp = (await import('sharp')).default;
  for (const levels of [0, 1]) {
    k.begin({ view, region: { y0: 0, y1: 1600 }, background: [0, 0, 0], shape: 'round', size: 1, edl: { strength: 1, radius: 1.4 }, maxSplat: Number(process.env.MAXSPLAT ?? 32) });
    let idBase = 0;
    data.forEach((d, i) => {
      const t = levels ? tables[i] : undefined;
      k.draw({ positions: d.positions, colors: colors[i], origin: d.centre, spacing: sel.nodes[i].node.spacing, idBase, sizes: t && { codes: d.codes!, spacings: t } });
      idBase += d.count;
    });
    const out = k.finish();
    const img = sharp(Buffer.from(out.color), { raw: { width: 2360, height: 1600, channels: 3 } });
    await img.clone().resize(1180, 800).png().toFile(`${process.env.JPEG}-l${levels}.png`);
    await img.clone().extract({ left: 900, top: 700, width: 700, height: 500 }).png().toFile(`${process.env.JPEG}-l${levels}-crop.png`);
    await img.clone().extract({ left: 200, top: 1000, width: 700, height: 500 }).png().toFile(`${process.env.JPEG}-l${levels}-ground.png`);
    let empty = 0;
    for (let j = 0; j < out.id.length; j++) if (!out.id[j]) empty++;
    console.log(`levels ${levels}: empty pixels ${empty} of ${out.id.length} (${(empty / out.id.length * 100).toFixed(2)} %)`);
  }
}
