/**
 * The disk space an ingest needs, checked before it starts: a billion points spill 36 GB of records, and
 * an ingest that runs out of disk after twenty minutes has wasted them (and filled the disk for everyone).
 */
import fs from 'node:fs';

export interface SpaceEstimate {
  /** Spill files at their peak: every record once, plus the roots the upper levels wait on. */
  spill: number;
  /** The dataset's files (nodes.bin), written while the spill files go. */
  output: number;
  /** What the file system must have free at the start. */
  total: number;
}

/**
 * Spill: every record is written once by the distribution (splits rewrite one cell at a time, removing
 * what they read) and chunk roots keep a sample for the upper levels. Measured on a generated scene of
 * 100 M points (PDRF 7, 36 B, npm run bench:scale): the store's work folder peaked at 1.00 × the records
 * (at the end of the distribution; the chunks' spill files go as their nodes are written), so 1.05 × is
 * asked for. Output: nodes.bin took 8.07 B/pt there (0.22 of the record) and 6.0 B/pt on the real sample
 * copies (0.18, npm run bench:ingest); 0.3 of the record leaves room for data that compresses worse. The
 * dataset grows while the spill files shrink, so the sum is an upper bound.
 */
export function spaceNeeded(points: number, recordLength: number): SpaceEstimate {
  const spill = Math.ceil(points * recordLength * 1.05);
  const output = Math.ceil(points * recordLength * 0.3);
  return { spill, output, total: spill + output };
}

/** Free bytes of the file system that holds `dir` (what an unprivileged writer may use). */
export function freeBytes(dir: string): number {
  const st = fs.statfsSync(dir);
  return st.bavail * st.bsize;
}

const gb = (b: number): string => (b >= 2 ** 30 ? `${(b / 2 ** 30).toFixed(1)} GiB` : `${(b / 2 ** 20).toFixed(1)} MiB`);

/**
 * Refuses an ingest the disk cannot hold, naming the folder, the bytes needed and the bytes free.
 * `free` replaces the file system's own figure (tests; VANTAGE_FREE_BYTES does the same for the CLI).
 */
export function checkSpace(dir: string, points: number, recordLength: number, free?: number): SpaceEstimate {
  const need = spaceNeeded(points, recordLength);
  const env = process.env.VANTAGE_FREE_BYTES;
  const have = free ?? (env !== undefined && env !== '' ? Number(env) : freeBytes(dir));
  if (!(have >= need.total)) {
    throw new Error(
      `not enough disk space in ${dir}: ${points.toLocaleString('en-US')} points of ${recordLength} B need about ${gb(need.total)} ` +
      `(${need.total.toLocaleString('en-US')} bytes: ${gb(need.spill)} of spill files and ${gb(need.output)} for the dataset) ` +
      `and ${gb(have)} (${have.toLocaleString('en-US')} bytes) are free; free some space or ingest into a store on a larger disk`,
    );
  }
  return need;
}
