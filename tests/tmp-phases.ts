import { ingest } from '@vantage/lod';
import fs from 'node:fs';
const t0 = performance.now(); let last = ''; let lt = t0;
const store = '/tmp/phase-store'; fs.rmSync(store, { recursive: true, force: true });
const cpu0 = process.cpuUsage();
const r = await ingest(store, [process.argv[2]], { onProgress: (p) => { if (p.phase !== last) { const t = performance.now(); console.log(`${last || 'start'} -> ${p.phase} at ${((t - t0) / 1000).toFixed(2)} s (+${((t - lt) / 1000).toFixed(2)})`); last = p.phase; lt = t; } } });
const c = process.cpuUsage(cpu0);
console.log(`done ${r.seconds.toFixed(2)} s, main-thread+workers cpu user ${(c.user / 1e6).toFixed(2)} s sys ${(c.system / 1e6).toFixed(2)}`);
