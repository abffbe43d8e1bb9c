/**
 * The dataset's thumbnail: a top-down view of the upper levels of its LOD index (root first, then whole
 * levels while they stay under a point budget), RGB where the points have colour, else an elevation
 * colour ramp, encoded as WebP by sharp. The upper levels are a spatially even sample of the whole dataset
 * (that is what the LOD index is), so a few hundred thousand points cover a 256-pixel image whatever the size
 * of the dataset, and the rendering costs the same for 1 M or 10 G points.
 */
import fs from 'node:fs';
import { decodeStoredNode, nodesFileIn, thumbnailFileIn, type NodeRecord } from '@vantage/store';
import type { PointChunk } from '@vantage/las/types';

export interface ThumbnailSource {
  /** Real bounds of every point. */
  min: number[];
  max: number[];
  /** Integer grid: real = int * scale + offset. */
  scale: number[];
  offset: number[];
  /** Every node of the index (any order). */
  nodes: NodeRecord[];
  /** Whether the points have red/green/blue, and the largest value of each (8-bit values in 16-bit fields are common). */
  rgbMax?: number;
  /** Decoded points of one node. */
  read(node: NodeRecord): PointChunk;
}

export interface ThumbnailOptions {
  /** Pixels along the longer side of the XY extent (the other side keeps the aspect). Default 256. */
  size?: number;
  /** Points read at most (whole levels, the root always). Default 400 000. */
  maxPoints?: number;
  /** WebP quality 1-100. Default 80. */
  quality?: number;
}

export interface Thumbnail {
  webp: Buffer;
  width: number;
  height: number;
}

/** An elevation ramp (low blue-green, through yellow, to high brown-white), as in hypsometric maps. */
const RAMP: [number, number, number][] = [
  [43, 131, 186], [102, 194, 165], [171, 221, 164], [230, 245, 152], [254, 224, 139], [244, 165, 98], [180, 110, 70], [245, 245, 245],
];

function ramp(t: number, out: Uint8ClampedArray, at: number): void {
  const x = Math.min(1, Math.max(0, t)) * (RAMP.length - 1);
  const i = Math.min(RAMP.length - 2, Math.floor(x));
  const f = x - i;
  for (let c = 0; c < 3; c++) out[at + c] = RAMP[i][c] + (RAMP[i + 1][c] - RAMP[i][c]) * f;
}

/** The nodes drawn: level by level from the root while the total stays within the budget. */
export function thumbnailNodes(nodes: NodeRecord[], maxPoints: number): NodeRecord[] {
  const byLevel = new Map<number, NodeRecord[]>();
  for (const n of nodes) if (n.numPoints > 0) byLevel.set(n.level, [...(byLevel.get(n.level) ?? []), n]);
  const out: NodeRecord[] = [];
  let total = 0;
  for (const level of [...byLevel.keys()].sort((a, b) => a - b)) {
    const ns = byLevel.get(level)!;
    const pts = ns.reduce((s, n) => s + n.numPoints, 0);
    if (out.length && total + pts > maxPoints) break;
    out.push(...ns);
    total += pts;
  }
  return out;
}

/** Image size keeping the XY aspect, `size` pixels along the longer side. */
export function thumbnailSize(min: number[], max: number[], size: number): { width: number; height: number } {
  const dx = Math.max(0, max[0] - min[0]), dy = Math.max(0, max[1] - min[1]);
  const long = Math.max(dx, dy);
  if (!(long > 0)) return { width: size, height: size };
  return { width: Math.max(1, Math.round((dx / long) * size)), height: Math.max(1, Math.round((dy / long) * size)) };
}

/**
 * Renders the thumbnail. Each pixel shows its highest point (a top-down view); pixels no point fell in take
 * the mean of their filled neighbours (two passes, closing the gaps between sparse upper-level points);
 * what stays empty is transparent.
 */
export async function renderThumbnail(src: ThumbnailSource, opts: ThumbnailOptions = {}): Promise<Thumbnail> {
  const size = opts.size ?? 256;
  const { width, height } = thumbnailSize(src.min, src.max, size);
  const dx = src.max[0] - src.min[0], dy = src.max[1] - src.min[1];
  const px = width / (dx > 0 ? dx : 1), py = height / (dy > 0 ? dy : 1);
  const n = width * height;
  const top = new Float64Array(n).fill(-Infinity);
  const rgba = new Uint8ClampedArray(n * 4);
  const rgb = src.rgbMax !== undefined;
  const shift = rgb && src.rgbMax! > 255 ? 8 : 0;
  const [sx, sy, sz] = src.scale, [ox, oy, oz] = src.offset;
  for (const node of thumbnailNodes(src.nodes, opts.maxPoints ?? 400_000)) {
    const c = src.read(node);
    // red/green/blue are u16 columns (formats.ts): numbers, never bigints.
    const r = c.attributes.red as Uint16Array | undefined, g = c.attributes.green as Uint16Array | undefined, b = c.attributes.blue as Uint16Array | undefined;
    for (let i = 0; i < c.count; i++) {
      const x = c.X[i] * sx + ox, y = c.Y[i] * sy + oy, z = c.Z[i] * sz + oz;
      const col = Math.min(width - 1, Math.max(0, Math.floor((x - src.min[0]) * px)));
      const row = height - 1 - Math.min(height - 1, Math.max(0, Math.floor((y - src.min[1]) * py)));
      const p = row * width + col;
      if (z <= top[p]) continue;
      top[p] = z;
      if (rgb && r && g && b) {
        rgba[p * 4] = r[i] >> shift; rgba[p * 4 + 1] = g[i] >> shift; rgba[p * 4 + 2] = b[i] >> shift;
      }
    }
  }
  if (!rgb) colourByElevation(top, rgba);
  for (let p = 0; p < n; p++) if (top[p] > -Infinity) rgba[p * 4 + 3] = 255;
  fillGaps(rgba, width, height, 2);
  // sharp (libvips) is loaded here, not with the module: an ingest's memory budget counts the whole process,
  // and by now its build has given its memory back.
  const sharp = (await import('sharp')).default;
  const webp = await sharp(Buffer.from(rgba.buffer), { raw: { width, height, channels: 4 } }).webp({ quality: opts.quality ?? 80 }).toBuffer();
  return { webp, width, height };
}

/** Ramp colours from the 2nd to the 98th percentile of the pixels' heights (a few noise returns must not flatten it). */
function colourByElevation(top: Float64Array, rgba: Uint8ClampedArray): void {
  const zs = top.filter((z) => z > -Infinity).sort();
  if (!zs.length) return;
  const lo = zs[Math.floor(zs.length * 0.02)], hi = zs[Math.min(zs.length - 1, Math.floor(zs.length * 0.98))];
  const span = hi - lo || 1;
  for (let p = 0; p < top.length; p++) if (top[p] > -Infinity) ramp((top[p] - lo) / span, rgba, p * 4);
}

/** Empty pixels with filled 8-neighbours take their mean, `passes` times (each pass reads the previous one's result). */
function fillGaps(rgba: Uint8ClampedArray, width: number, height: number, passes: number): void {
  for (let pass = 0; pass < passes; pass++) {
    const src = rgba.slice();
    for (let row = 0; row < height; row++) {
      for (let col = 0; col < width; col++) {
        const p = (row * width + col) * 4;
        if (src[p + 3]) continue;
        let k = 0, r = 0, g = 0, b = 0;
        for (let dr = -1; dr <= 1; dr++) {
          for (let dc = -1; dc <= 1; dc++) {
            const rr = row + dr, cc = col + dc;
            if (rr < 0 || rr >= height || cc < 0 || cc >= width) continue;
            const q = (rr * width + cc) * 4;
            if (!src[q + 3]) continue;
            r += src[q]; g += src[q + 1]; b += src[q + 2]; k++;
          }
        }
        // Two filled neighbours at least: a lone point does not grow into a blob.
        if (k < 2) continue;
        rgba[p] = r / k; rgba[p + 1] = g / k; rgba[p + 2] = b / k; rgba[p + 3] = 255;
      }
    }
  }
}

/**
 * Renders the thumbnail of a dataset folder being built (its finished `nodes.bin`) and writes
 * `thumbnail.webp` into it, so the thumbnail is published with the folder, in the same rename.
 */
export async function writeFolderThumbnail(
  folder: string, nodes: NodeRecord[], grid: { scale: number[]; offset: number[]; min: number[]; max: number[] },
  dims: { name: string; max?: number }[], opts: ThumbnailOptions = {},
): Promise<{ width: number; height: number; bytes: number }> {
  const fd = fs.openSync(nodesFileIn(folder), 'r');
  try {
    const red = dims.find((d) => d.name === 'red'), green = dims.find((d) => d.name === 'green'), blue = dims.find((d) => d.name === 'blue');
    const rgbMax = red && green && blue ? Math.max(red.max ?? 65535, green.max ?? 65535, blue.max ?? 65535) : undefined;
    const t = await renderThumbnail({
      ...grid, nodes, rgbMax,
      read(node) {
        const buf = Buffer.allocUnsafe(node.byteSize);
        if (fs.readSync(fd, buf, 0, node.byteSize, node.byteOffset) !== node.byteSize) throw new Error(`node ${node.key} is truncated in ${nodesFileIn(folder)}`);
        return decodeStoredNode(buf);
      },
    }, opts);
    fs.writeFileSync(thumbnailFileIn(folder), t.webp);
    return { width: t.width, height: t.height, bytes: t.webp.length };
  } finally {
    fs.closeSync(fd);
  }
}
