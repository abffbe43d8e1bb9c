import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { spawn } from 'node:child_process';
import { Command, CommanderError, InvalidArgumentError } from 'commander';
import { ASPRS_CLASS_NAMES, openPointFile, createPointWriter, type LasHeader } from '@vantage/las';
import { DEFAULT_MEMORY, datasetIdFrom, ingest, sceneInputName, type IngestProgress } from '@vantage/lod';
import { Store, resolveCrsOverride } from '@vantage/store';
import { CLUSTER_FLAGS, clusterSettings, describeClusterSettings, isClusterMode } from '@vantage/cluster/config';
import { Progress } from './progress.ts';
import { nodesCmd, runCmd, validateCmd } from './run.ts';
import { exportCmd } from './export.ts';
import { clusterIngest, workerCmd } from './worker.ts';
import { accessCmd, checkUser, setIngestAccess, tokenCreate, userAdd, userList } from './access.ts';
import {
  StoppedError, commandEnded, commandStarted, exitWhenDone, installFatalHandlers, installSignalHandlers, onStop, reportError,
  requestStop, signalExitCode, stopRequested, untilStop,
} from './lifecycle.ts';

/** Parses sizes such as 512M, 2G, 1.5GiB or 25% (of RAM). */
export function parseBytes(v: string): number {
  const m = /^(\d+(?:\.\d+)?)\s*(%|[kmgt]?i?b?)?$/i.exec(v.trim());
  if (!m) throw new InvalidArgumentError(`"${v}" is not a size (examples: 512M, 2G, 25%)`);
  const n = Number(m[1]);
  const unit = (m[2] ?? '').toLowerCase();
  if (unit === '%') return Math.floor((n / 100) * os.totalmem());
  const pow = { '': 0, k: 1, m: 2, g: 3, t: 4 }[unit.replace(/i?b$/, '')] ?? 0;
  return Math.floor(n * 1024 ** pow);
}

function parseCount(v: string): number {
  const m = /^(\d+(?:\.\d+)?)([kmb]?)$/i.exec(v.trim());
  if (!m) throw new InvalidArgumentError(`"${v}" is not a count (examples: 100000, 2.5M)`);
  const f = { '': 1, k: 1e3, m: 1e6, b: 1e9 }[m[2].toLowerCase()]!;
  const n = Math.round(Number(m[1]) * f);
  if (n < 1) throw new InvalidArgumentError('count must be at least 1');
  return n;
}

function parseIntOpt(v: string): number {
  const n = Number(v);
  if (!Number.isInteger(n)) throw new InvalidArgumentError(`"${v}" is not an integer`);
  return n;
}

const fmt = (n: number): string => n.toLocaleString('en-US');
const mib = (n: number): string => `${(n / 2 ** 20).toFixed(1)} MiB`;

function out(json: boolean, data: unknown, text: () => string): void {
  process.stdout.write(json ? `${JSON.stringify(data, null, 2)}\n` : `${text()}\n`);
}

async function info(file: string, o: { json?: boolean; counts?: boolean }): Promise<void> {
  const reader = await openPointFile(file);
  const h = reader.header;
  const classes = new Map<number, number>();
  const returns = new Map<number, number>();
  // Closed on every path: a file that fails while its points are read left its handle open (found by npm run fuzz).
  try {
    if (o.counts !== false) {
      const bar = new Progress('reading', h.pointCount, 'points', !o.json);
      let done = 0;
      for await (const c of reader.chunks({ maxPoints: 1 << 18 })) {
        const cls = c.attributes.classification as Uint8Array;
        const rn = c.attributes.returnNumber as Uint8Array;
        for (let i = 0; i < c.count; i++) {
          classes.set(cls[i], (classes.get(cls[i]) ?? 0) + 1);
          returns.set(rn[i], (returns.get(rn[i]) ?? 0) + 1);
        }
        done += c.count;
        bar.update(done);
      }
      bar.stop();
    }
  } finally {
    await reader.close();
  }
  // After a whole pass the reader knows the points' true bounds and what lied in the header (stale bounds, counts).
  const seen = o.counts !== false ? reader.seenBounds() : undefined;
  const warnings = reader.warnings;
  const classCounts = Object.fromEntries([...classes].sort((a, b) => a[0] - b[0]));
  const data = {
    file: path.resolve(file), version: `${h.versionMajor}.${h.versionMinor}`, pointFormat: h.pointFormat,
    recordLength: h.recordLength, compressed: h.compressed, copc: h.copc, pointCount: h.pointCount,
    scale: h.scale, offset: h.offset, min: h.min, max: h.max, crs: h.crs,
    systemIdentifier: h.systemIdentifier, generatingSoftware: h.generatingSoftware,
    creation: { day: h.creationDay, year: h.creationYear },
    dimensions: h.dimensions.map((d) => ({ name: d.name, type: d.type, ...(d.extra ? { extra: true } : {}), ...(d.scale !== undefined ? { scale: d.scale, offset: d.offset } : {}) })),
    vlrs: h.vlrs.map((v) => ({ userId: v.userId, recordId: v.recordId, description: v.description, bytes: v.data.length })),
    evlrs: h.evlrs.map((v) => ({ userId: v.userId, recordId: v.recordId, description: v.description, bytes: v.data.length })),
    ...(o.counts !== false ? { classCounts, returnCounts: Object.fromEntries([...returns].sort((a, b) => a[0] - b[0])) } : {}),
    ...(h.headerPointCount !== h.pointCount ? { headerPointCount: h.headerPointCount } : {}),
    ...(seen ? { bounds: seen } : {}),
    ...(warnings.length ? { warnings } : {}),
  };
  out(!!o.json, data, () => {
    const dec = h.scale.map((sc) => Math.max(0, Math.min(12, Math.ceil(-Math.log10(sc) - 1e-9))));
    const b = (a: number, v: number): string => v.toFixed(dec[a]);
    const lines = [
      `${data.file}`,
      `  LAS ${data.version}, point format ${h.pointFormat} (${h.recordLength} bytes)${h.compressed ? ', LAZ' : ''}${h.copc ? ' (COPC)' : ''}`,
      `  points       ${fmt(h.pointCount)}`,
      // the points' own bounds when they were read, else the header's
      `  bounds       x ${b(0, (seen ?? h).min[0])} … ${b(0, (seen ?? h).max[0])}${seen ? '   (of the points)' : ''}`,
      `               y ${b(1, (seen ?? h).min[1])} … ${b(1, (seen ?? h).max[1])}`,
      `               z ${b(2, (seen ?? h).min[2])} … ${b(2, (seen ?? h).max[2])}`,
      `  scale        ${h.scale.join(' ')}   offset ${h.offset.join(' ')}`,
      `  CRS          ${crsLine(h)}`,
      `  software     ${h.generatingSoftware || '-'} / ${h.systemIdentifier || '-'}`,
      `  dimensions   ${h.dimensions.map((d) => d.name + (d.extra ? '*' : '')).join(', ')}`,
    ];
    if (h.vlrs.length || h.evlrs.length) lines.push(`  VLRs         ${[...h.vlrs, ...h.evlrs].map((v) => `${v.userId}/${v.recordId}`).join(', ')}`);
    for (const w of warnings) lines.push(`  warning      ${w}`);
    if (o.counts !== false) {
      lines.push('  classes');
      for (const [c, n] of Object.entries(classCounts)) lines.push(`    ${String(c).padStart(3)}  ${fmt(n).padStart(14)}  ${ASPRS_CLASS_NAMES[Number(c)]?.toLowerCase() ?? ''}`);
    }
    return lines.join('\n');
  });
}

function crsLine(h: LasHeader): string {
  const c = h.crs;
  if (c.source === 'none') return 'none';
  const name = /^[A-Z_]+\["([^"]+)"/.exec(c.wkt ?? '')?.[1];
  return [c.epsg ? `EPSG:${c.epsg}` : undefined, name, `(${c.source})`, c.warning ? `WARNING: ${c.warning}` : undefined].filter(Boolean).join(' ');
}

async function generate(o: { points: number; seed: number; epochs: number; out: string; json?: boolean }): Promise<void> {
  if (o.epochs !== 1 && o.epochs !== 2) throw new Error('--epochs must be 1 or 2');
  const ext = path.extname(o.out).toLowerCase();
  if (ext !== '.las' && ext !== '.laz') throw new Error(`--out must end in .las or .laz, got "${o.out}"`);
  fs.mkdirSync(path.dirname(path.resolve(o.out)), { recursive: true });
  const { describeScene, generateScene, sceneChanges } = await import('@vantage/scene');
  const files: string[] = [];
  const t0 = performance.now();
  for (let e = 1; e <= o.epochs; e++) {
    const file = o.epochs === 1 ? o.out : o.out.replace(/(\.la[sz])$/i, `-epoch${e}$1`);
    const opts = { points: o.points, seed: o.seed, epoch: e as 1 | 2 };
    const sc = describeScene(opts);
    const w = await createPointWriter(file, {
      pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' },
      generatingSoftware: 'vantage generate', systemIdentifier: `vantage scene seed ${o.seed} epoch ${e}`,
    });
    const bar = new Progress(`epoch ${e}`, o.points, 'points', !o.json);
    let done = 0;
    const keepRunning = onStop(() => {}); // the loop below stops at its next chunk
    try {
      for (const chunk of generateScene(opts)) {
        const sig = stopRequested();
        if (sig) throw new StoppedError(sig, 'generate', `${file} was not written`);
        await w.writeChunk(chunk);
        done += chunk.count;
        bar.update(done);
      }
      await w.close();
    } catch (err) {
      await w.abort();
      throw err;
    } finally {
      keepRunning();
      bar.stop();
    }
    files.push(path.resolve(file));
  }
  let changes: string | undefined;
  if (o.epochs === 2) {
    changes = path.resolve(o.out.replace(/\.la[sz]$/i, '-changes.json'));
    const tmp = `${changes}.tmp-${process.pid}`;
    fs.writeFileSync(tmp, JSON.stringify(sceneChanges({ points: o.points, seed: o.seed, epoch: 2 }), null, 2));
    fs.renameSync(tmp, changes);
  }
  const seconds = (performance.now() - t0) / 1000;
  out(!!o.json, { files, changes, points: o.points, seed: o.seed, seconds }, () =>
    [...files.map((f) => `wrote ${f}`), ...(changes ? [`wrote ${changes}`] : []),
      `${fmt(o.points * o.epochs)} points in ${seconds.toFixed(1)} s`].join('\n'));
}

/** How long a stopped ingest may take to end on its own before the process ends. */
const INGEST_STOP_MS = 2000;

async function ingestCmd(files: string[], o: { into: string; memory?: number; workers?: number; dataset?: string; public?: boolean; owner?: string; compression?: number; crs?: string; json?: boolean; scene?: number; seed?: number; storage?: string; db?: string; redis?: string }): Promise<void> {
  if (o.scene !== undefined && files.length) throw new Error('--scene generates the input: give it or LAS/LAZ files, not both');
  if (o.scene === undefined && o.seed !== undefined) throw new Error('--seed is an option of --scene');
  if (o.scene === undefined && !files.length) throw new Error('give the LAS/LAZ files to ingest, or --scene <points> for a generated scene');
  for (const f of files) if (!fs.existsSync(f)) throw new Error(`${f}: no such file`);
  // A generated scene streams from the generator into the ingest's workers: no input file (1 B points would be 36 GB).
  if (o.scene !== undefined) files = [sceneInputName({ points: o.scene, seed: o.seed })];
  if (o.crs !== undefined) {
    try { resolveCrsOverride(o.crs, '--crs'); } catch (e) { throw new Error((e as Error).message); }
  }
  if (o.compression !== undefined && !(o.compression >= 0 && o.compression <= 11)) throw new Error(`--compression must be 0…11, got ${o.compression}`);
  const shared = await clusterSettings({ storage: o.storage, db: o.db, redis: o.redis });
  // With --db the users and rights are the shared database's (schema `access`), as the servers'.
  if (o.owner) await checkUser(o.into, o.owner, shared.db);
  // Cluster mode (--redis): the tasks go to `vantage worker` processes; --storage / --db: published into them.
  const cl = await clusterIngest(shared);
  // One dataset per file, unless --dataset joins them.
  const groups = o.dataset ? [{ id: o.dataset, files }] : files.map((f) => ({ id: datasetIdFrom(f), files: [f] }));
  const results: {
    id: string; points: number; nodes: number; depth: number; bytes: number; bytesPerPoint: number; seconds: number;
    pointsPerSecond: number; peakRss: number; phases: Record<string, number>; frame: string; quadKey: string; crsWarning?: string; warnings?: string[];
  }[] = [];
  for (const g of groups) {
    const what = `ingest of ${g.id}`;
    const before = stopRequested();
    if (before) throw new StoppedError(before, what);
    let bar: Progress | undefined;
    let phase = '';
    const onProgress = (p: IngestProgress): void => {
      // A stop ends the ingest at its next progress report: an error thrown here fails it like any other
      // (its job marked failed, its workers ended, its work folder removed; nothing published).
      const sig = stopRequested();
      if (sig) throw new StoppedError(sig, what);
      if (p.phase !== phase) {
        bar?.stop();
        phase = p.phase;
        bar = new Progress(`${g.id} ${p.phase}`, p.total, p.unit, !o.json);
      }
      bar!.update(p.done);
    };
    const onWarning = (m: string): void => { bar?.stop(); process.stderr.write(`warning: ${m}\n`); };
    // Reports can be seconds apart (one large chunk): should none come soon, end the process. The store stays
    // consistent all the same (a dataset appears only when complete; the next open removes the work folder).
    const stopSoon = onStop((sig) => setTimeout(() => {
      bar?.stop();
      reportError(new StoppedError(sig, what));
      process.exit(signalExitCode(sig));
    }, INGEST_STOP_MS).unref());
    let r;
    try {
      r = await ingest(o.into, g.files, { id: g.id, memory: o.memory, workers: o.workers, compressionLevel: o.compression, crs: o.crs, onProgress, onWarning, cluster: cl.cluster, openStore: cl.openStore })
        .catch(async (e) => { await cl.close(); throw e; });
    } finally {
      stopSoon();
      bar?.stop();
    }
    await setIngestAccess(o.into, [r.dataset.id], { public: o.public, owner: o.owner }, shared.db);
    results.push({
      id: r.dataset.id, points: r.dataset.pointCount, nodes: r.dataset.nodeCount, depth: r.dataset.depth,
      bytes: r.dataset.bytes, bytesPerPoint: r.bytesPerPoint, seconds: r.seconds,
      pointsPerSecond: r.dataset.pointCount / r.seconds, peakRss: r.peakRss, phases: r.phases, frame: r.dataset.frame, quadKey: r.dataset.quadKey,
      ...(r.dataset.crs.warning ? { crsWarning: r.dataset.crs.warning } : {}),
      ...(r.warnings.length ? { warnings: r.warnings } : {}),
    });
  }
  await cl.close();
  out(!!o.json, { store: path.resolve(o.into), datasets: results }, () => results.map((r) =>
    `${r.id}: ${fmt(r.points)} points, ${fmt(r.nodes)} nodes, depth ${r.depth}, ${mib(r.bytes)} (${r.bytesPerPoint.toFixed(2)} B/pt) ` +
    `in ${r.seconds.toFixed(1)} s (${fmt(Math.round(r.pointsPerSecond))} pts/s, peak RSS ${mib(r.peakRss)})` +
    (r.crsWarning ? `\n  warning: ${r.crsWarning}` : '')).join('\n'));
}

function datasetsCmd(storeDir: string, o: { json?: boolean }): void {
  const store = Store.open(storeDir, { create: false });
  try {
    const list = store.listDatasets().map((d) => ({
      id: d.id, name: d.name, points: d.pointCount, nodes: d.nodeCount, depth: d.depth, bytes: d.bytes,
      bytesPerPoint: d.bytes / Math.max(1, d.pointCount), crs: d.crs.epsg ? `EPSG:${d.crs.epsg}` : d.crs.source,
      frame: d.frame, quadKey: d.quadKey, min: d.min, max: d.max, createdAt: d.createdAt,
      layers: store.listLayers(d.id).map((l) => l.name),
    }));
    out(!!o.json, { store: path.resolve(storeDir), datasets: list }, () => {
      if (!list.length) return 'no datasets';
      const head = ['id', 'points', 'nodes', 'depth', 'bytes', 'B/pt', 'crs', 'layers'];
      const rows = list.map((d) => [d.id, fmt(d.points), fmt(d.nodes), String(d.depth), mib(d.bytes), d.bytesPerPoint.toFixed(2), d.crs, d.layers.join(', ') || '-']);
      const w = head.map((h, i) => Math.max(h.length, ...rows.map((r) => r[i].length)));
      return [head, ...rows].map((r) => r.map((c, i) => (i === 0 || i >= 6 ? c.padEnd(w[i]) : c.padStart(w[i]))).join('  ').trimEnd()).join('\n');
    });
  } finally {
    store.close();
  }
}

/** Names a folder may hold and still become a store: a store's own files, hidden files, a file system's lost+found. */
const STORE_OWN = /^(catalog|access|jobs|uploads)\.sqlite(-wal|-shm|-journal)?$|^(datasets|tmp|files|pipelines|lost\+found)$|^\./;

/**
 * The store `serve` serves: an existing one, or a new empty one in a folder that does not exist yet or holds
 * nothing else (users may come first: "vantage user add" makes access.sqlite), so that a user can start
 * empty and upload through the web app. A file, or a folder of other things, is refused rather than
 * littered with a store's files. Returns whether it created the store.
 */
function serveStore(dir: string): boolean {
  if (fs.existsSync(path.join(dir, 'catalog.sqlite'))) return false;
  if (fs.existsSync(dir)) {
    if (!fs.statSync(dir).isDirectory()) throw new Error(`--store ${dir}: a file, not a folder`);
    const other = fs.readdirSync(dir).filter((n) => !STORE_OWN.test(n));
    if (other.length) {
      throw new Error(`--store ${dir}: not a Vantage store (no catalog.sqlite) and not empty (${other.slice(0, 3).join(', ')}${other.length > 3 ? ', …' : ''}); give a store, an empty folder or a new one`);
    }
  }
  Store.open(dir, { create: true }).close();
  return true;
}

async function serveCmd(o: { store: string; port: number; host: string; workers?: number; open?: boolean; json?: boolean; maxJobsPerUser?: number; quotaBytes?: number; maxUploadBytes?: number; storage?: string; db?: string; redis?: string }): Promise<void> {
  if (o.port < 0 || o.port > 65535) throw new Error(`--port must be 0…65535, got ${o.port}`);
  if (o.maxJobsPerUser !== undefined && o.maxJobsPerUser < 1) throw new Error(`--max-jobs-per-user must be at least 1, got ${o.maxJobsPerUser}`);
  // Cluster mode (--storage/--db/--redis or their variables): the store folder is this replica's local cache, the
  // shared state is in the services, and the replicas (one process each) scale behind a load balancer.
  const shared = await clusterSettings({ storage: o.storage, db: o.db, redis: o.redis });
  const clustered = isClusterMode(shared);
  if (clustered && o.workers !== undefined && o.workers !== 1) throw new Error(`--workers ${o.workers}: in cluster mode a server is one process; run more replicas behind the load balancer instead (README "Cluster mode")`);
  const workers = o.workers ?? (clustered ? 1 : Math.min(os.availableParallelism(), 4));
  if (!Number.isInteger(workers) || workers < 1 || workers > 64) throw new Error(`--workers must be 1…64, got ${o.workers}`);
  const cluster = (await import('node:cluster')).default;
  // Check (or create) the store before forking, so a bad --store fails once, clearly.
  const created = cluster.isPrimary && !clustered && serveStore(o.store);
  if (created) process.stderr.write(`created an empty store at ${path.resolve(o.store)}\n`);
  if (workers > 1 && cluster.isPrimary) return servePrimary(o, workers, cluster, created);
  if (clustered && !o.json) process.stderr.write(`cluster mode: ${describeClusterSettings(shared)}\n`);
  const { openServer } = await import('@vantage/server');
  const server = await openServer({ storeDir: o.store, maxJobsPerUser: o.maxJobsPerUser, quotaBytes: o.quotaBytes, maxUploadBytes: o.maxUploadBytes, ...shared });
  let running;
  try {
    running = await server.listen(o.port, o.host);
  } catch (e) {
    await server.close();
    const err = e as NodeJS.ErrnoException;
    if (err.code === 'EADDRINUSE') throw new Error(`port ${o.port} on ${o.host} is already in use (try --port 0)`);
    throw e;
  }
  if (cluster.isWorker) {
    // The primary reports the URL; a worker serves until the primary tells it to stop (SIGTERM), or is gone.
    process.once('disconnect', () => requestStop('SIGTERM'));
    process.send?.({ type: 'listening', url: running.url });
    await untilStop();
    await running.close();
    cluster.worker?.disconnect(); // the channel to the primary would keep this process alive
    return;
  }
  announce(o, running.url, server.store.listDatasets().length, 1, created);
  await untilStop();
  await running.close();
}

/** Several server processes share one listening socket (node:cluster): the tile API is read-only. */
async function servePrimary(o: { store: string; port: number; host: string; open?: boolean; json?: boolean }, workers: number, cluster: typeof import('node:cluster').default, created: boolean): Promise<void> {
  let port = o.port;
  if (port === 0) {
    // Pick the port once, so every worker listens on the same one.
    const net = await import('node:net');
    port = await new Promise<number>((resolve, reject) => {
      const probe = net.createServer().once('error', reject).listen(0, o.host, () => {
        const p = (probe.address() as import('node:net').AddressInfo).port;
        probe.close(() => resolve(p));
      });
    });
  }
  cluster.setupPrimary({ args: process.argv.slice(2).map((a, i, all) => (all[i - 1] === '--port' ? String(port) : a)) });
  const forks = Array.from({ length: workers }, () => cluster.fork({ VANTAGE_SERVE_PORT: String(port) }));
  let stopping = false;
  const url = await new Promise<string>((resolve, reject) => {
    let up = 0;
    for (const w of forks) {
      w.on('message', (m: { type?: string; url?: string }) => { if (m.type === 'listening' && ++up === workers) resolve(m.url!); });
      w.once('exit', (code) => { if (!stopping) reject(new Error(`a server worker exited with code ${code} (is port ${port} free?)`)); });
    }
  }).catch(async (e) => {
    stopping = true;
    for (const w of forks) if (!w.isDead()) w.process.kill('SIGKILL');
    throw e;
  });
  const store = Store.open(o.store, { create: false });
  const n = store.listDatasets().length;
  store.close();
  announce(o, url, n, workers, created);
  await untilStop();
  stopping = true;
  // Each worker drains its own connections within the server's grace period; one that has not ended a
  // little after it is killed.
  const { DEFAULT_CLOSE_GRACE_MS } = await import('@vantage/server');
  await Promise.all(forks.map((w) => new Promise<void>((resolve) => {
    if (w.isDead()) return resolve();
    const kill = setTimeout(() => w.process.kill('SIGKILL'), DEFAULT_CLOSE_GRACE_MS + 2000);
    w.once('exit', () => { clearTimeout(kill); resolve(); });
    w.process.kill('SIGTERM');
  })));
}

function announce(o: { store: string; open?: boolean; json?: boolean }, url: string, datasets: number, workers: number, created: boolean): void {
  out(!!o.json, { url, ...(created ? { created: true } : {}) }, () =>
    `serving ${path.resolve(o.store)} (${datasets} dataset${datasets === 1 ? '' : 's'}, ${workers} process${workers === 1 ? '' : 'es'}) at ${url}\npress Ctrl+C to stop`);
  if (!o.open) return;
  const opener = process.platform === 'darwin' ? 'open' : process.platform === 'win32' ? 'explorer' : 'xdg-open';
  const browse = url.replace('//0.0.0.0:', '//127.0.0.1:').replace('//[::]:', '//[::1]:');
  try {
    spawn(opener, [browse], { stdio: 'ignore', detached: true }).on('error', () => {
      process.stderr.write(`vantage: could not open a browser (${opener}); open ${browse} yourself\n`);
    }).unref();
  } catch {
    process.stderr.write(`vantage: could not open a browser; open ${browse} yourself\n`);
  }
}

export function program(): Command {
  const p = new Command('vantage')
    .description('Vantage: ingest, index and serve massive LiDAR point clouds')
    .version('0.1.0')
    .showHelpAfterError()
    .exitOverride();
  p.command('info')
    .description('show a LAS/LAZ file: header, CRS, bounds, dimensions and counts per class')
    .argument('<file>', 'LAS or LAZ (COPC too) file')
    .option('--no-counts', 'header only: skip reading the points for class counts')
    .option('--json', 'machine-readable output')
    .action(info);
  p.command('generate')
    .description('write a deterministic airborne-style demo scene with ASPRS ground truth (LAS 1.4, PDRF 7)')
    .option('--points <n>', 'number of points per epoch (e.g. 2M)', parseCount, 1_000_000)
    .option('--seed <n>', 'random seed', parseIntOpt, 1)
    .option('--epochs <n>', '1, or 2 for a second epoch with known changes (+ <out>-changes.json)', parseIntOpt, 1)
    .option('--out <file>', 'output .las or .laz', 'demo.laz')
    .option('--json', 'machine-readable output')
    .action(generate);
  p.command('ingest')
    .description('build the level-of-detail index of LAS/LAZ files into a store (one dataset per file unless --dataset)')
    .argument('[files...]', 'LAS/LAZ files')
    .requiredOption('--into <store>', 'store folder (created if missing)')
    .option('--scene <points>', 'instead of files: a generated scene of this many points (as vantage generate --points, e.g. 1B), streamed from the generator', parseCount)
    .option('--seed <n>', 'random seed of the --scene (default 1)', parseIntOpt)
    .option('--dataset <id>', 'put all files into one dataset with this id')
    .option('--memory <size>', `memory budget of the whole process (e.g. 2G, 25%); default ${mib(DEFAULT_MEMORY)}`, parseBytes)
    .option('--workers <n>', 'worker threads (default: all cores)', parseIntOpt)
    .option('--compression <q>', 'brotli quality of node payloads, 0-11 (default 2; 4 is ~4 % smaller and 10-25 % slower to ingest)', parseIntOpt)
    .option('--public', 'anyone may view the dataset (default: private, visible to administrators and whoever gets rights)')
    .option('--owner <user>', 'the user who owns the dataset (and may grant rights on it)')
    .option('--crs <crs>', "the dataset's CRS instead of the files' own: EPSG:<code> (e.g. EPSG:25832) or a WKT")
    .option(CLUSTER_FLAGS.redis.flag, `cluster mode: the ingest's tasks go to \`vantage worker\` processes through this queue (--workers and --memory still plan the chunks); needs --storage. ${CLUSTER_FLAGS.redis.help}`)
    .option(CLUSTER_FLAGS.storage.flag, `publish the dataset's payloads there (with --redis: the tasks' files go through it too). ${CLUSTER_FLAGS.storage.help}`)
    .option(CLUSTER_FLAGS.db.flag, `publish the dataset into this catalog (and --public / --owner into its users and rights). ${CLUSTER_FLAGS.db.help}`)
    .option('--json', 'machine-readable output')
    .action(ingestCmd);
  p.command('worker')
    .description('take tasks of ingests and pipelines from the work queue (--redis) and run them, files through the shared storage (--storage); stops after its running tasks on SIGTERM')
    .option('--store <dir>', 'local folder for task files and cached inputs (default: the system temp folder)')
    .option('--concurrency <n>', 'tasks at once, each in a worker thread (default: all cores, at most 8)', parseIntOpt)
    .option('--queue <name>', 'queue name (default vantage)')
    .option(CLUSTER_FLAGS.redis.flag, CLUSTER_FLAGS.redis.help)
    .option(CLUSTER_FLAGS.storage.flag, CLUSTER_FLAGS.storage.help)
    .option(CLUSTER_FLAGS.db.flag, `${CLUSTER_FLAGS.db.help} (accepted for the tasks that need it; the ingest's do not)`)
    .option('--json', 'machine-readable output: prints {"ready": true, …} once it takes tasks')
    .action(workerCmd);
  p.command('datasets')
    .description("list a store's datasets: points, nodes, depth, bytes on disk, bytes per point")
    .argument('<store>', 'store folder')
    .option('--json', 'machine-readable output')
    .action(datasetsCmd);
  p.command('export')
    .description('write a stored dataset, or a box / class subset of it, as COPC, LAZ or LAS (every attribute and layer; layers as extra bytes)')
    .argument('<dataset>', 'dataset id')
    .requiredOption('--store <dir>', 'store folder')
    .requiredOption('--format <format>', 'copc, laz, las or 3dtiles (a folder: tileset.json + tiles/*.glb)')
    .requiredOption('--out <file>', 'output file (e.g. site.copc.laz)')
    .option('--bbox <box>', 'only points in minx,miny,minz,maxx,maxy,maxz (dataset CRS, bounds included)')
    .option('--classes <list>', 'only points of these ASPRS classes, e.g. 2,6')
    .option('--workers <n>', 'worker threads: 3dtiles making tiles (default: all cores), copc/laz compressing (default: cores - 1, 1 to 2)', parseIntOpt)
    .option('--json', 'machine-readable output')
    .action(exportCmd);
  p.command('serve')
    .description('serve a store over HTTP: the tile API (/api) and the web viewer (when apps/web is built)')
    .requiredOption('--store <dir>', 'store folder (a new or empty folder becomes an empty store)')
    .option('--port <n>', 'TCP port (0: any free port)', parseIntOpt, 8080)
    .option('--host <addr>', 'address to listen on (0.0.0.0 for every interface)', '127.0.0.1')
    .option('--workers <n>', 'server processes sharing the port (default: cores, at most 4)', parseIntOpt)
    .option('--max-jobs-per-user <n>', 'processing jobs a user (not an administrator) may run or queue at once; more get 429 (default 2)', parseIntOpt)
    .option('--quota-bytes <size>', "bytes a user's folder <store>/files/<user> (and, for uploads, their unfinished uploads) may hold before their jobs and uploads get 413 (e.g. 500G; default 10G)", parseBytes)
    .option('--max-upload-bytes <size>', 'largest single upload to /api/uploads (e.g. 200G; default 100G)', parseBytes)
    .option(CLUSTER_FLAGS.storage.flag, CLUSTER_FLAGS.storage.help)
    .option(CLUSTER_FLAGS.db.flag, CLUSTER_FLAGS.db.help)
    .option(CLUSTER_FLAGS.redis.flag, CLUSTER_FLAGS.redis.help)
    .option('--open', 'open the viewer in the default browser')
    .option('--json', 'machine-readable output: prints {"url": …} once listening')
    .action(serveCmd);
  const collect = (v: string, prev: string[]): string[] => [...prev, v];
  p.command('run')
    .description('run a pipeline plan (JSON) with a live progress view per node and a summary at the end')
    .argument('<plan>', 'plan file, e.g. pipelines/outliers.json')
    .option('--set <node.option=value>', 'set a node option (repeatable), e.g. --set read.path=in.laz', collect, [])
    .option('--workers <n>', 'kernel worker threads (default: all cores)', parseIntOpt)
    .option('--memory <size>', 'memory budget for packages and buffers (e.g. 2G, 25%)', parseBytes)
    .option('--package-points <n>', 'largest package in points (default: from the memory budget)', parseCount)
    .option('--store <dir>', 'record the run as a job in <dir>/jobs.sqlite (resumable, listed by the server)')
    .option(CLUSTER_FLAGS.redis.flag, `cluster mode: the kernel tasks (neighbourhood tiles, voxel packages) go to \`vantage worker\` processes through this queue; needs --storage. ${CLUSTER_FLAGS.redis.help}`)
    .option(CLUSTER_FLAGS.storage.flag, `with --redis: where the tasks' data goes (shared with the workers); with --db: the cluster store's payloads. ${CLUSTER_FLAGS.storage.help}`)
    .option(CLUSTER_FLAGS.db.flag, `cluster mode, with --store: the plan runs on the cluster's store (its store options bound to --store, this host's folder; needs --storage) and is recorded as a job in the shared database. ${CLUSTER_FLAGS.db.help}`)
    .option('--no-progress', 'no live progress view')
    .option('--json', 'machine-readable summary')
    .action(runCmd);
  const user = p.command('user').description("users of a store's server (<store>/access.sqlite), or of a cluster's shared database (--db)");
  // With --db (VANTAGE_DB) the users and rights are the cluster's (schema `access`): --store is then not needed.
  const STORE_OR_DB = 'store folder (not needed with --db)';
  const ACCESS_DB = `the cluster's shared database of users and rights instead of <store>/access.sqlite. ${CLUSTER_FLAGS.db.help}`;
  user.command('add')
    .description('create a user; the password comes from standard input (--password-stdin) or VANTAGE_PASSWORD')
    .argument('<username>', 'login name')
    .option('--store <dir>', STORE_OR_DB)
    .option(CLUSTER_FLAGS.db.flag, ACCESS_DB)
    .option('--admin', 'an administrator (sees and manages everything)')
    .option('--display-name <name>', 'name shown to others')
    .option('--password-stdin', 'read the password from standard input')
    .option('--json', 'machine-readable output')
    .action(userAdd);
  user.command('list')
    .description('list the users')
    .option('--store <dir>', STORE_OR_DB)
    .option(CLUSTER_FLAGS.db.flag, ACCESS_DB)
    .option('--json', 'machine-readable output')
    .action(userList);
  p.command('token')
    .description('API tokens for scripts (Authorization: Bearer <token>)')
    .command('create')
    .description('create an API token for a user (printed once)')
    .argument('<username>', 'the user')
    .option('--store <dir>', STORE_OR_DB)
    .option(CLUSTER_FLAGS.db.flag, ACCESS_DB)
    .option('--name <name>', 'what the token is for', 'cli')
    .option('--days <n>', 'expire after n days', parseIntOpt)
    .option('--json', 'machine-readable output')
    .action(tokenCreate);
  p.command('access')
    .description("show or change a dataset's rights: public flag, owner, grants")
    .argument('<dataset>', 'dataset id')
    .requiredOption('--store <dir>', 'store folder (with --db: this host\'s local folder, which keeps a copy of the shared catalog)')
    .option(CLUSTER_FLAGS.db.flag, `${ACCESS_DB}; the dataset is looked up in the shared catalog (needs --storage)`)
    .option(CLUSTER_FLAGS.storage.flag, `with --db: the storage of the shared catalog's payloads. ${CLUSTER_FLAGS.storage.help}`)
    .option('--public', 'anyone may view it')
    .option('--private', 'only its owner, grantees and administrators')
    .option('--owner <user>', 'set the owner')
    .option('--grant <user=level>', 'give view, edit or admin rights (repeatable)', collect, [])
    .option('--revoke <user>', "take a user's grant away (repeatable)", collect, [])
    .option('--json', 'machine-readable output')
    .action(accessCmd);
  const pipeline = p.command('pipeline').description('pipeline node types and plans');
  pipeline.command('nodes')
    .description('list the node types with their options, defaults, ports and attributes')
    .option('--json', 'machine-readable output (options as JSON Schema)')
    .action(nodesCmd);
  pipeline.command('validate')
    .description('check a plan without running it')
    .argument('<plan>', 'plan file')
    .option('--set <node.option=value>', 'set a node option (repeatable)', collect, [])
    .option('--json', 'machine-readable output')
    .action(validateCmd);
  return p;
}

/** Runs one command; errors become one line on stderr and an exit code. Embeddable: touches no process-wide state. */
export async function main(argv: string[]): Promise<number> {
  commandStarted();
  try {
    await program().parseAsync(argv);
    // A rejection nobody handled while the command ran is a failure too, even if the command ended well.
    const unhandled = commandEnded();
    if (!unhandled) return 0;
    reportError(unhandled.reason);
    return 1;
  } catch (e) {
    commandEnded();
    if (e instanceof CommanderError) return e.exitCode;
    reportError(e);
    return e instanceof StoppedError ? e.exitCode : 1;
  }
}

/** The `vantage` process (bin/vantage.js): main plus the process-wide parts, fatal errors, stop signals and exit. */
export async function cli(argv: string[]): Promise<void> {
  installFatalHandlers();
  installSignalHandlers();
  exitWhenDone(await main(argv));
}
