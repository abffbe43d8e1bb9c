/**
 * npm run bench:panorama — server-rendered panoramas (issue 16, Figures) on the 20 M-point demo scene.
 *
 * 1. The store: .vantage/bench/panorama/ (generate 20M + ingest; skipped when built, panorama/store.ts).
 * 2. The reference: a bare C loop (panorama/bare.c, gcc -O2 into a temp folder) projecting every stored point
 *    analytically into both ODS eyes, 1 px splats and a depth test, no LOD / splat sizes / EDL; checked first to
 *    draw where projection.ts says. Timed on these cores in this run.
 * 3. The engine: PanoramaRenderer directly, ODS 2360×3200 and mono equirect 4096×2048, cold (a fresh renderer)
 *    and warm (new headings, new positions nearby): points drawn, nodes, seconds per stage, JPEG bytes.
 * 4. End to end: the HTTP API on loopback (cold, warm, disk cache) and the phone viewer's viewpoint change
 *    (Chromium, `__vantage.thin.goTo`).
 * Prints markdown tables for docs/benchmarks.md. Exits non-zero only for errors, never for speed (the figures
 * are figures; the issue's targets are printed beside them).
 *
 * BENCH_PANORAMA_BUDGET: points drawn (default: the engine's own default for the view);
 * BENCH_PANORAMA_SKIP=bare,engine,client (any of them): leave out the bare loop, the engine series, the HTTP /
 * browser part (to rerun one part; the ratios need bare and engine).
 */
import { execFileSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import { PanoramaRenderer } from '@vantage/panorama';
import { projectPoint } from '@vantage/panorama/projection';
import { Store } from '@vantage/store';
import { checkBare, compileBare, runBare, type BareResult } from './panorama/bare.ts';
import { endToEnd } from './panorama/client.ts';
import { STAGES, selectionWant, series, type Row } from './panorama/engine.ts';
import { ensureFlatPoints } from './panorama/points.ts';
import { BENCH_DIR, ensureBenchStore } from './panorama/store.ts';

type V3 = [number, number, number];
const log = (s: string) => console.error(s);
const SEED_SECONDS: [number, number] = [4.2, 5.3]; // the seed's ODS 2360×3200 on a GTX 1070 (issue 16)
const TARGET = { warm: 0.5, cold: 2 };
const budget = process.env.BENCH_PANORAMA_BUDGET ? Number(process.env.BENCH_PANORAMA_BUDGET) : undefined;
const skip = new Set((process.env.BENCH_PANORAMA_SKIP ?? '').split(',').filter(Boolean));

function machine(): string {
  const cpu = os.cpus()[0]?.model ?? 'unknown CPU';
  const nproc = execFileSync('nproc', { encoding: 'utf8' }).trim();
  const load = os.loadavg().map((l) => l.toFixed(2)).join(' ');
  return `${new Date().toISOString()} · ${cpu} · nproc ${nproc} · load ${load} · Node ${process.version}`;
}

const start = machine();
log(`panorama bench: ${start}`);
const built = ensureBenchStore(log);
const flat = ensureFlatPoints(built.store, built.dataset, BENCH_DIR);
const store = Store.open(built.store, { create: false });
const meta = store.getDataset(built.dataset)!;
const ds = { meta, layers: store.listLayers(meta.id) };

// ------------------------------------------------------------------ viewpoints (ground + 1.7 m, the engine's rule)
const cx = (meta.min[0] + meta.max[0]) / 2, cy = (meta.min[1] + meta.max[1]) / 2;
const probe = new PanoramaRenderer(store, { workers: 1 });
const at = async (dx: number, dy: number): Promise<V3> => {
  const v = await probe.viewpoints([ds], { at: [cx + dx, cy + dy] });
  if (!v.length) throw new Error(`no viewpoint at ${cx + dx}, ${cy + dy}`);
  return v[0].position;
};
// A: the scene's centre; then steps of 10–20 m (a walk), and the phone viewer's own walk elsewhere.
const A = await at(0, 0);
const near = [await at(10, 5), await at(-8, 14), await at(18, -12)];
const thinWalk = [await at(60, 60), await at(72, 60), await at(72, 75), await at(58, 82)];
await probe.close();

// ------------------------------------------------------------------ the bare C loop
const bare = compileBare();
checkBare(bare.exe, bare.dir, projectPoint);
const odsView = { width: 2360, height: 3200, position: A.map((v, i) => v - flat.origin[i]) as V3, heading: 0, ipd: 0.064 };
let bare2: BareResult | null = null, bare1: BareResult | null = null;
if (!skip.has('bare')) {
  log('bare loop: 2 threads …');
  bare2 = runBare(bare.exe, flat.file, odsView, { threads: 2, repeats: 5 });
  bare1 = runBare(bare.exe, flat.file, odsView, { threads: 1, repeats: 3 });
}
fs.rmSync(bare.dir, { recursive: true, force: true });
const rate = (b: BareResult) => b.points / b.median;

// ------------------------------------------------------------------ the engine
const want = {
  ods: selectionWant(store, meta.id, { projection: 'ods', width: 2360, height: 3200, position: A }),
  mono: selectionWant(store, meta.id, { projection: 'equirect', width: 4096, height: 2048, position: A }),
};
let ods: Row[] = [], mono: Row[] = [];
if (!skip.has('engine')) {
  log('engine: ods 2360×3200 …');
  ods = await series(store, ds, { projection: 'ods', width: 2360, height: 3200, positions: [A, ...near], budget });
  log('engine: equirect 4096×2048 …');
  mono = await series(store, ds, { projection: 'equirect', width: 4096, height: 2048, positions: [A, ...near], budget });
}
store.close();

// ------------------------------------------------------------------ end to end
const e2e = skip.has('client') ? null : await endToEnd(built.store, built.dataset, { http: [A, near[0]], thin: thinWalk }, log);

// ------------------------------------------------------------------ report
const end = machine();
const f = (x: number, d = 3) => x.toFixed(d);
const int = (x: number) => Math.round(x).toLocaleString('en-US');
const median = (xs: number[]) => { const s = [...xs].sort((a, b) => a - b); return s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2; };

console.log(`\n## panorama bench\n\nstart: ${start}\nend:   ${end}`);
console.log(`store: ${built.store} · ${built.dataset}: ${int(meta.pointCount)} points, ${int(meta.nodeCount)} nodes, depth ${meta.depth}` +
  (built.seconds.generate !== null ? ` · generated in ${f(built.seconds.generate, 1)} s` : '') + (built.seconds.ingest !== null ? ` · ingested in ${f(built.seconds.ingest, 1)} s` : ''));
console.log(`viewpoint A: ${A.map((v) => f(v, 2)).join(', ')} (scene centre, ground + 1.7 m); positions nearby: ${near.map((p) => `${f(p[0] - A[0], 0)},${f(p[1] - A[1], 0)} m`).join('; ')}`);

if (bare2 && bare1) {
  console.log(`\n### Reference: bare C loop (${bare.compiler}, -O2), ODS 2360×3200 at A, ${int(bare2.points)} points, 1 px splats, depth test, no LOD / splat size / EDL`);
  console.log('| threads | median s | best s | points/s | covered pixels |\n|---|---|---|---|---|');
  for (const b of [bare2, bare1]) console.log(`| ${b.threads} | ${f(b.median)} | ${f(b.best)} | ${int(rate(b))} | ${int(b.covered)} |`);
}

console.log('\n### LOD selection at A: what the angular criterion asks for (budget 30 M) and what the default budget keeps');
console.log('| view | points wanted | nodes | default budget | points at the default | cut by it |\n|---|---|---|---|---|---|');
for (const [name, w] of [['ODS 2360×3200', want.ods], ['equirect 4096×2048', want.mono]] as const) {
  console.log(`| ${name} | ${int(w.wanted)}${w.truncated ? ' (30 M reached)' : ''} | ${w.nodes} | ${int(w.budget)} | ${int(w.atDefault)} | ${w.truncatedAtDefault ? 'yes' : 'no'} |`);
}

const table = (title: string, rows: Row[]) => {
  console.log(`\n### ${title}`);
  console.log(`| run | points drawn | nodes (loaded) | ${STAGES.map((s) => `${s} s`).join(' | ')} | JPEG bytes |`);
  console.log(`|---|---|---|${STAGES.map(() => '---').join('|')}|---|`);
  for (const r of rows) {
    console.log(`| ${r.what} (heading ${r.heading}°) | ${int(r.points)} | ${r.nodes} (${r.loadedNodes}) | ${STAGES.map((s) => f(r.seconds[s])).join(' | ')} | ${int(r.bytes)} |`);
  }
};
if (ods.length) table('Engine: ODS 2360×3200 (both eyes), PanoramaRenderer, rgb, round splats size 1, EDL 1/1.4', ods);
if (mono.length) table('Engine: mono equirect 4096×2048', mono);

const summary = (rows: Row[]) => {
  const cold = rows.filter((r) => r.what === 'cold'), warm = rows.filter((r) => r.what.startsWith('warm'));
  return { cold: median(cold.map((r) => r.seconds.total)), warm: median(warm.map((r) => r.seconds.total)), points: median(warm.map((r) => r.points)), worstWarm: Math.max(...warm.map((r) => r.seconds.total)) };
};
if (ods.length && mono.length && bare2 && bare1) {
  const so = summary(ods), sm = summary(mono);
  const bareSame = so.points / rate(bare2);
  console.log('\n### Summary and ratios');
  console.log(`- ODS 2360×3200: warm ${f(so.warm)} s median (worst ${f(so.worstWarm)} s; target < ${TARGET.warm} s), cold ${f(so.cold)} s median (target < ${TARGET.cold} s), ${int(so.points)} points drawn (median warm)`);
  console.log(`- equirect 4096×2048: warm ${f(sm.warm)} s median (worst ${f(sm.worstWarm)} s), cold ${f(sm.cold)} s median`);
  console.log(`- bare C loop: ${int(rate(bare2))} points/s on 2 threads (${int(rate(bare1))} on 1); the same ${int(so.points)} points would take it ${f(bareSame)} s`);
  console.log(`- Vantage warm ODS / bare loop for the same point count: ${f(so.warm / bareSame, 2)}× (Vantage adds LOD selection, colouring, splat sizes, EDL, JPEG)`);
  console.log(`- the seed's time (GTX 1070, ${SEED_SECONDS[0]}–${SEED_SECONDS[1]} s) / Vantage warm ODS: ${f(SEED_SECONDS[0] / so.warm, 1)}–${f(SEED_SECONDS[1] / so.warm, 1)} (above 1: Vantage faster); / Vantage cold: ${f(SEED_SECONDS[0] / so.cold, 1)}–${f(SEED_SECONDS[1] / so.cold, 1)}`);
}

if (e2e) {
  console.log('\n### End to end on loopback: GET /api/panoramas (303 followed, to the last byte)');
  // The server's own figure for its render (X-Vantage-Panorama: the renderer's stats), so the rest is the API's part.
  const rendered = (h: string | null): string => {
    try { const t = (JSON.parse(h ?? 'null') as { seconds?: { total?: number }; cached?: boolean } | null); return t?.cached ? 'cached' : t?.seconds?.total !== undefined ? f(t.seconds.total) : 'n/a'; } catch { return 'n/a'; }
  };
  console.log('| request | size | s (request → last byte) | render s (server stats) | bytes |\n|---|---|---|---|---|');
  // A disk-cache hit's header repeats the stats of the render that made the file: say so.
  for (const r of e2e.http) console.log(`| ${r.projection} ${r.what} | ${r.width}×${r.height} | ${f(r.seconds)} | ${r.what.includes('disk cache') ? `cache hit (its render: ${rendered(r.stats)})` : rendered(r.stats)} | ${int(r.bytes)} |`);
  console.log('\n### Phone viewer (/thin, Chromium 390×844 @2x, SwiftShader): viewpoint change, goTo → full panorama on screen');
  console.log(`first image after navigation: ${e2e.firstImageMs === null ? 'n/a' : `${int(e2e.firstImageMs)} ms`}`);
  console.log('| step | ms | image asked for | images loaded so far | point payload requests |\n|---|---|---|---|---|');
  for (const r of e2e.thin) console.log(`| ${r.what} | ${int(r.ms)} | ${r.image} | ${r.images} | ${r.payloadRequests} |`);
  console.log(`median viewpoint change: ${int(median(e2e.thin.map((r) => r.ms)))} ms`);
}
