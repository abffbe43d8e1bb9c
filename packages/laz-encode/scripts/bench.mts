// Encode throughput / ratio on real files: node --import tsx packages/laz-encode/scripts/bench.mts pdal/autzen_trim.laz ...
import { LazEncoder } from '../src/index.js';
import { decodeFile, DATA } from '../test/helpers.js';
for (const f of process.argv.slice(2)) {
  const d = await decodeFile(`${DATA}/${f}`);
  const enc = new LazEncoder(d.pdrf, d.recordLength);
  let best = Infinity, bytes = 0;
  for (let rep = 0; rep < 8; rep++) {
    const t0 = performance.now();
    bytes = 0;
    for (let s = 0; s < d.count; s += 50000) {
      const n = Math.min(50000, d.count - s);
      bytes += enc.compressChunk(d.records.subarray(s * d.recordLength, (s + n) * d.recordLength), n).length;
    }
    best = Math.min(best, performance.now() - t0);
  }
  console.log(f, 'pdrf', d.pdrf, 'pts', d.count, 'Mpts/s', (d.count / best / 1000).toFixed(2), 'bytes/pt', (bytes / d.count).toFixed(3), 'orig file bytes/pt', (d.fileSize / d.count).toFixed(3));
}
