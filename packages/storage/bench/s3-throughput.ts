/**
 * PUT/s and GET/s of 16 KiB objects through S3BlobStore on a SeaweedFS started here (loopback), sequential and
 * with 16 requests in flight, and the start-to-ready time of the server. Run: npx tsx packages/storage/bench/s3-throughput.ts [count]
 */
import { randomBytes } from 'node:crypto';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { startSeaweedfs } from '@vantage/cluster';
import { cachedBlobStore, openBlobStore } from '@vantage/storage';

const count = Number(process.argv[2] ?? 2000);
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'sw-bench-'));
const sw = await startSeaweedfs({ dir });
try {
  console.log(`SeaweedFS ready ${(sw.readyMs / 1000).toFixed(2)} s after start`);
  Object.assign(process.env, sw.env);
  const b = openBlobStore(sw.storageUrl('bench'));
  const body = randomBytes(16 * 1024);
  await b.put('warm/0', body); // the first write makes the bucket and grows the volumes (seconds)
  const run = async (label: string, inFlight: number, op: (i: number) => Promise<unknown>) => {
    let next = 0;
    const t = performance.now();
    await Promise.all(Array.from({ length: inFlight }, async () => {
      while (next < count) await op(next++);
    }));
    const s = (performance.now() - t) / 1000;
    console.log(`${label.padEnd(28)} ${(count / s).toFixed(0).padStart(6)} /s  (${count} × 16 KiB in ${s.toFixed(2)} s, ${inFlight} in flight)`);
  };
  for (const inFlight of [1, 16]) {
    await run(`PUT`, inFlight, (i) => b.put(`o${inFlight}/${i}`, body));
    await run(`GET`, inFlight, (i) => b.get(`o${inFlight}/${i}`));
  }
  const c = cachedBlobStore(b, { maxBytes: 256 * 1024 * 1024 });
  await run('GET cached (first pass)', 16, (i) => c.get(`o16/${i}`));
  await run('GET cached (hits)', 16, (i) => c.get(`o16/${i}`));
  await b.close();
} finally {
  await sw.stop();
  fs.rmSync(dir, { recursive: true, force: true });
}
