/** The chunk builders' record files: a chunk's records read in, the records a subtree root keeps written out. */
import fs from 'node:fs';

/**
 * Reads record files one after the other into `into(count)`, the buffer the chunk builder holds them in
 * (lod.wasm's memory for the WASM builder); returns the count.
 */
export function readRecords(files: { path: string; count: number }[], rl: number, into: (count: number) => Uint8Array): number {
  const count = files.reduce((s, f) => s + f.count, 0);
  const records = into(count);
  let at = 0;
  for (const f of files) {
    const want = f.count * rl;
    const fd = fs.openSync(f.path, 'r');
    try {
      let off = 0;
      while (off < want) {
        const n = fs.readSync(fd, records, at + off, Math.min(want - off, 1 << 26), off);
        if (n <= 0) throw new Error(`${f.path} is shorter than its ${f.count} points`);
        off += n;
      }
    } finally {
      fs.closeSync(fd);
    }
    at += want;
  }
  return count;
}

/** Writes the records a subtree root still holds, for the next level up. */
export function writeRootRecords(file: string, records: Uint8Array, points: Uint32Array, rl: number): void {
  fs.writeFileSync(file, pickRecords(records, rl, points));
}

/** Removes record files that were read (a merge's inputs, once merged). */
export function removeRecords(files: { path: string }[]): void {
  for (const f of files) fs.rmSync(f.path, { force: true });
}

/**
 * The records of `points`, in that order, as one buffer. Copying whole records and decoding each node's
 * block is cheaper than decoding the chunk once and gathering every column per node (a random read per
 * value of each of 20-30 columns).
 */
export function pickRecords(records: Uint8Array, rl: number, points: Uint32Array): Uint8Array {
  const n = points.length;
  const out = new Uint8Array(n * rl);
  // Leaves hold long runs of consecutive records (a scan line's points inside one octant): one native
  // copy per run; isolated records (the samples of inner nodes) are copied element by element.
  const wide = rl % 2 === 0 && records.byteOffset % 2 === 0;
  const w = rl >> 1;
  const src16 = wide ? new Uint16Array(records.buffer, records.byteOffset, records.byteLength >> 1) : undefined;
  const dst16 = wide ? new Uint16Array(out.buffer) : undefined;
  let i = 0;
  while (i < n) {
    const first = points[i];
    let j = i + 1;
    while (j < n && points[j] === points[j - 1] + 1) j++;
    if (j - i >= 8) {
      out.set(records.subarray(first * rl, (first + j - i) * rl), i * rl);
    } else if (src16 && dst16) {
      for (let k = i; k < j; k++) {
        const p = points[k] * w, o = k * w;
        for (let b = 0; b < w; b++) dst16[o + b] = src16[p + b];
      }
    } else {
      for (let k = i; k < j; k++) {
        const p = points[k] * rl, o = k * rl;
        for (let b = 0; b < rl; b++) out[o + b] = records[p + b];
      }
    }
    i = j;
  }
  return out;
}
