import fs from 'node:fs';
import path from 'node:path';
import { openPointFile, type Bounds3, type LasHeader } from '@vantage/las';
import type { DatasetLayout } from './layout.ts';
import { distributeScenePart } from './scene-source.ts';

/**
 * Out-of-core distribution of raw point records into cells of one octree level ("chunks").
 * Each cell buffers records and appends them to its spill file; memory stays at
 * cells × buffer size. Cells that end up too big for one worker are split again from their spill file.
 */
export interface Cell {
  key: string;
  count: number;
  spillPath: string;
  buf: Uint8Array;
  fill: number;
}

/** A distributed cell: its records in spill files, to be read in this order (file order of the input). */
export interface CellFiles {
  key: string;
  count: number;
  files: { path: string; count: number }[];
}

/** Rewrites record X/Y/Z from one file's grid to the dataset's (exact when the scales agree). */
export function regrid(records: Uint8Array, count: number, rl: number, from: Pick<LasHeader, 'scale' | 'offset'>, layout: DatasetLayout): void {
  const dv = new DataView(records.buffer, records.byteOffset, records.byteLength);
  for (let a = 0; a < 3; a++) {
    const fs_ = from.scale[a], fo = from.offset[a], ts = layout.scale[a], to = layout.offset[a];
    if (fs_ === ts && fo === to) continue;
    for (let i = 0, p = a * 4; i < count; i++, p += rl) {
      dv.setInt32(p, Math.round((dv.getInt32(p, true) * fs_ + fo - to) / ts), true);
    }
  }
}

/**
 * One part of an input file (a range of LAS records or of LAZ chunks), read, put on the dataset's grid and
 * distributed into its own spill files. Parts run in parallel workers; concatenating their cells in part
 * order gives exactly what one sequential pass over the file gives.
 */
export interface DistributeTask {
  kind: 'distribute';
  file: string;
  /** A range of LAS records or LAZ chunks of `file`, or a part of a generated scene (`file` a scene input: scene-source.ts). */
  part: { points: [number, number] } | { lazChunks: [number, number] } | { scene: number };
  level: number;
  dir: string;
  maxBuffered: number;
  layout: DatasetLayout;
}

export interface DistributeResult {
  cells: CellFiles[];
  count: number;
  /** Real bounds of the part's points as the file gives them (undefined for an empty part). */
  seen?: Bounds3;
  /** Records outside the dataset cube (the header bounds were stale), in the dataset grid; see growCube. */
  outside?: OutsideFile;
}

/** Records that fell outside the cube, and their integer-grid bounds (x, y, z minima then maxima). */
export interface OutsideFile { path: string; count: number; grid: number[] }

export async function distributePart(task: DistributeTask): Promise<DistributeResult> {
  if ('scene' in task.part) return distributeScenePart({ ...task, part: task.part });
  const r = await openPointFile(task.file);
  try {
    const h = r.header;
    const d = new Distributor(task.layout, task.level, task.dir, task.maxBuffered);
    let count = 0;
    const opts = 'points' in task.part ? { pointRange: task.part.points } : { lazChunkRange: task.part.lazChunks };
    for await (const b of r.records({ maxPoints: 1 << 18, reuse: true, ...opts })) {
      regrid(b.data, b.count, h.recordLength, h, task.layout);
      try {
        d.add(b.data, b.count);
      } catch (e) {
        throw new Error(`${h.path}: ${(e as Error).message}`);
      }
      count += b.count;
    }
    const outside = d.outside();
    return { cells: d.finish(), count, seen: r.seenBounds(), ...(outside ? { outside } : {}) };
  } finally {
    await r.close();
  }
}

/** Cells of several parts joined by key, files in part order. */
export function joinCells(parts: CellFiles[][]): CellFiles[] {
  const byKey = new Map<string, CellFiles>();
  for (const cells of parts) {
    for (const c of cells) {
      const j = byKey.get(c.key);
      if (j) { j.count += c.count; j.files.push(...c.files); } else byKey.set(c.key, { key: c.key, count: c.count, files: [...c.files] });
    }
  }
  return [...byKey.values()];
}

export class Distributor {
  readonly cells = new Map<number, Cell>();
  private readonly shift: number;
  private readonly dim: number;
  private readonly side: number;
  private last: Cell | undefined;
  private lastId = -1;
  /** Bytes held in cell buffers; past `maxBuffered` full cells are written out instead of growing. */
  private allocated = 0;
  /** Records outside the cube: kept aside, never dropped (the ingest grows the cube to take them). */
  private out: Cell | undefined;
  private readonly outGrid = [Infinity, Infinity, Infinity, -Infinity, -Infinity, -Infinity];

  constructor(
    private readonly layout: DatasetLayout,
    readonly level: number,
    private readonly dir: string,
    private readonly maxBuffered: number,
    /** Key of the cube being distributed ('r' for the whole dataset) and its origin. */
    private readonly parentKey = 'r',
    private readonly origin: [number, number, number] = layout.cubeMin,
  ) {
    this.shift = layout.cubeBits - level;
    this.dim = 2 ** (level - (parentKey.length - 1));
    this.side = 2 ** (layout.cubeBits - (parentKey.length - 1));
    fs.mkdirSync(dir, { recursive: true });
  }

  private cellFor(cx: number, cy: number, cz: number): Cell {
    const id = (cx * this.dim + cy) * this.dim + cz;
    if (id === this.lastId) return this.last!;
    let c = this.cells.get(id);
    if (!c) {
      let key = this.parentKey;
      const depth = this.level - (this.parentKey.length - 1);
      for (let b = depth - 1; b >= 0; b--) key += String((((cx >> b) & 1) << 2) | (((cy >> b) & 1) << 1) | ((cz >> b) & 1));
      c = { key, count: 0, spillPath: path.join(this.dir, `${key}.bin`), buf: new Uint8Array(0), fill: 0 };
      fs.writeFileSync(c.spillPath, new Uint8Array(0));
      this.cells.set(id, c);
    }
    this.last = c;
    this.lastId = id;
    return c;
  }

  /** Adds `count` records; every record must already be on the dataset's integer grid. */
  add(records: Uint8Array, count: number): void {
    const rl = this.layout.recordLength;
    const dv = new DataView(records.buffer, records.byteOffset, records.byteLength);
    const [ox, oy, oz] = this.origin;
    const s = this.shift;
    const lim = this.dim - 1;
    const side = this.side;
    // Consecutive records usually fall in the same cell (scan order): copy them as one run.
    let run: Cell | undefined;
    let runStart = 0;
    for (let i = 0, p = 0; i < count; i++, p += rl) {
      const rx = dv.getInt32(p, true) - ox, ry = dv.getInt32(p + 4, true) - oy, rz = dv.getInt32(p + 8, true) - oz;
      const c = rx < 0 || ry < 0 || rz < 0 || rx >= side || ry >= side || rz >= side
        ? this.outsideCell(rx + ox, ry + oy, rz + oz)
        : this.cellFor(Math.min(lim, rx >> s), Math.min(lim, ry >> s), Math.min(lim, rz >> s));
      if (c !== run) {
        if (run) this.append(run, records, runStart, p);
        run = c;
        runStart = p;
      }
    }
    if (run) this.append(run, records, runStart, count * rl);
  }

  private outsideCell(x: number, y: number, z: number): Cell {
    const g = this.outGrid;
    if (x < g[0]!) g[0] = x; if (y < g[1]!) g[1] = y; if (z < g[2]!) g[2] = z;
    if (x > g[3]!) g[3] = x; if (y > g[4]!) g[4] = y; if (z > g[5]!) g[5] = z;
    if (!this.out) {
      this.out = { key: 'outside', count: 0, spillPath: path.join(this.dir, 'outside.bin'), buf: new Uint8Array(0), fill: 0 };
      fs.writeFileSync(this.out.spillPath, new Uint8Array(0));
    }
    // not the last-cell cache: the next record is most likely inside again
    this.lastId = -1;
    return this.out;
  }

  /** The records kept aside as outside the cube (call before finish). */
  outside(): OutsideFile | undefined {
    if (!this.out) return undefined;
    this.flushCell(this.out);
    return { path: this.out.spillPath, count: this.out.count, grid: [...this.outGrid] };
  }

  private append(c: Cell, records: Uint8Array, from: number, to: number): void {
    const rl = this.layout.recordLength;
    while (from < to) {
      if (c.fill + rl > c.buf.length) this.grow(c, rl);
      const take = Math.min(to - from, Math.floor((c.buf.length - c.fill) / rl) * rl);
      c.buf.set(records.subarray(from, from + take), c.fill);
      c.fill += take;
      c.count += take / rl;
      from += take;
    }
  }

  private grow(c: Cell, rl: number): void {
    const cap = Math.max(rl, Math.min(4 << 20, this.maxBuffered >> 4));
    if (c.buf.length + rl > cap) { this.flushCell(c); return; }
    const size = Math.min(cap, Math.max(rl * 256, c.buf.length * 2));
    // Past the budget a cell writes out and keeps its buffer: releasing buffers to regrow them left up to
    // twice the budget of garbage per part (a worker collects only between tasks). New cells still get a
    // small buffer, so the budget may be exceeded by that much per cell.
    if (c.buf.length && this.allocated + size - c.buf.length > this.maxBuffered) { this.flushCell(c); return; }
    const nb = new Uint8Array(size - (size % rl));
    nb.set(c.buf.subarray(0, c.fill));
    this.allocated += nb.length - c.buf.length;
    c.buf = nb;
  }

  private flushCell(c: Cell): void {
    if (!c.fill) return;
    fs.appendFileSync(c.spillPath, c.buf.subarray(0, c.fill));
    c.fill = 0;
  }

  finish(): CellFiles[] {
    for (const c of this.cells.values()) {
      this.flushCell(c);
      c.buf = new Uint8Array(0);
    }
    return [...this.cells.values()].map((c) => ({ key: c.key, count: c.count, files: [{ path: c.spillPath, count: c.count }] }));
  }
}

let splitBlock = new Uint8Array(0);

/** Splits an oversized cell into its children `levels` levels down, reading its spill file in blocks. */
export function splitCell(layout: DatasetLayout, cell: CellFiles, levels: number, dir: string, maxBuffered: number, origin: [number, number, number]): CellFiles[] {
  const level = cell.key.length - 1 + levels;
  const d = new Distributor(layout, level, dir, maxBuffered, cell.key, origin);
  const rl = layout.recordLength;
  // One read block for every split of the ingest (a fresh 16 MB block per cell was garbage until the next GC).
  if (splitBlock.length < rl) splitBlock = new Uint8Array(Math.max(1, Math.floor((4 << 20) / rl)) * rl);
  const block = splitBlock.subarray(0, Math.floor(splitBlock.length / rl) * rl);
  for (const f of cell.files) {
    const fd = fs.openSync(f.path, 'r');
    try {
      let pos = 0;
      for (;;) {
        const n = fs.readSync(fd, block, 0, block.length, pos);
        if (n <= 0) break;
        pos += n;
        d.add(block, Math.floor(n / rl));
      }
    } finally {
      fs.closeSync(fd);
    }
    fs.rmSync(f.path);
  }
  return d.finish();
}

/**
 * The smallest cube, grown from the dataset's by doubling, that also holds the grid box [lo, hi]: each
 * doubling keeps the old cube as one octant of the new one, so every key 'r…' of the old cube becomes
 * 'r' + prefix + '…' and nothing distributed so far moves. Null when no growth is needed.
 */
export function growCube(cubeMin: [number, number, number], cubeBits: number, lo: number[], hi: number[]): { cubeMin: [number, number, number]; cubeBits: number; prefix: string } | null {
  const min: [number, number, number] = [...cubeMin];
  let bits = cubeBits, prefix = '';
  const covered = (): boolean => [0, 1, 2].every((a) => lo[a]! >= min[a] && hi[a]! < min[a] + 2 ** bits);
  while (!covered()) {
    const side = 2 ** bits;
    let digit = 0;
    for (let a = 0; a < 3; a++) {
      // grow towards the points: below on an axis they are under, else above
      if (lo[a]! < min[a]) { min[a] -= side; digit |= 4 >> a; }
    }
    prefix = String(digit) + prefix;
    bits++;
  }
  return prefix ? { cubeMin: min, cubeBits: bits, prefix } : null;
}

/**
 * Distributes the records kept outside the old cube into the grown one: each into the largest cell that
 * does not hold the old cube, i.e. the octant where its path leaves the prefix. Cells too large for one
 * worker are split later like any other.
 */
export function distributeOutside(layout: DatasetLayout, prefix: string, files: OutsideFile[], dir: string): CellFiles[] {
  fs.mkdirSync(dir, { recursive: true });
  const rl = layout.recordLength;
  const [ox, oy, oz] = layout.cubeMin;
  const cells = new Map<string, { path: string; count: number; parts: Uint8Array[] }>();
  for (const f of files) {
    const data = fs.readFileSync(f.path);
    const dv = new DataView(data.buffer, data.byteOffset, data.byteLength);
    for (let i = 0, p = 0; i < f.count; i++, p += rl) {
      const rx = dv.getInt32(p, true) - ox, ry = dv.getInt32(p + 4, true) - oy, rz = dv.getInt32(p + 8, true) - oz;
      let key = 'r';
      for (let d = 0; d < prefix.length; d++) {
        const b = layout.cubeBits - 1 - d;
        const digit = String((((rx / 2 ** b) & 1) << 2) | (((ry / 2 ** b) & 1) << 1) | ((rz / 2 ** b) & 1));
        key += digit;
        if (digit !== prefix[d]) break;
      }
      let c = cells.get(key);
      if (!c) cells.set(key, (c = { path: path.join(dir, `${key}.bin`), count: 0, parts: [] }));
      c.parts.push(data.subarray(p, p + rl));
      c.count++;
    }
    fs.rmSync(f.path, { force: true });
  }
  return [...cells.entries()].map(([key, c]) => {
    fs.writeFileSync(c.path, Buffer.concat(c.parts));
    return { key, count: c.count, files: [{ path: c.path, count: c.count }] };
  });
}
