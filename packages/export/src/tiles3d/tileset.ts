/**
 * A stored dataset as 3D Tiles 1.1: an explicit tileset.json mirroring the LOD octree (refine ADD: the LOD
 * stores each point once, children add points) and one GLB per node with points. Bounding boxes are in the
 * root's frame (frame.ts), built from a 3×3×3 sample of each node's tight bounds (a projected box is
 * slightly curved in ENU) and padded, then grown to hold the children's.
 */
import fs from 'node:fs/promises';
import os from 'node:os';
import path from 'node:path';
import type { DatasetMeta, LayerMeta, NodeRecord, Store } from '@vantage/store';
import { DatasetSource, type DatasetFiles } from '../source.ts';
import { encodeGlb, meshoptReady, metadataId, quantizationStep, type GlbAttribute } from './glb.ts';
import { tileFrame, type TileFrame } from './frame.ts';
import { glbsInWorkers, tileBatches } from './parallel.ts';

export interface TilesetJson {
  asset: { version: '1.1'; generator?: string; extras?: Record<string, unknown> };
  geometricError: number;
  root: TileJson;
}
export interface TileJson {
  boundingVolume: { box: number[] };
  geometricError: number;
  refine?: 'ADD' | 'REPLACE';
  transform?: number[];
  content?: { uri: string };
  children?: TileJson[];
  /** quantizationStep: the tile's POSITION step per frame axis (east, north, up): `Tiles3dExport.step`. */
  extras?: { quantizationStep: number[] };
}

interface Box { min: number[]; max: number[] }

export interface WriteDirOptions {
  /**
   * Worker threads generating the GLBs (the calling thread writes the files); default
   * `os.availableParallelism()`, never more than there are batches of tiles. 1: every tile on the calling
   * thread. The files are the same bytes either way.
   */
  workers?: number;
}

export class Tiles3dExport {
  readonly frame: TileFrame;
  readonly meta: DatasetMeta;
  private tileBoxes: Map<string, Box> | undefined;
  /** Each node's own box (its points only): what its positions are quantized over; computed on first use. */
  private readonly own = new Map<string, Box>();
  private readonly byKey: Map<string, NodeRecord>;
  private readonly layerNames: string[];
  private readonly layerAttrs: { layer: string; name: string; type: string; noData: number }[];

  private constructor(private readonly src: DatasetSource) {
    this.meta = src.meta;
    this.frame = tileFrame(this.meta);
    this.byKey = new Map(src.nodes.map((n) => [n.key, n]));
    const layers = src.files.layers.map((l) => l.meta);
    this.layerNames = layers.map((l) => l.name);
    this.layerAttrs = layers.flatMap((l) => l.attributes.map((a) => ({ layer: l.name, name: a.name, type: a.type, noData: a.noData === 'NaN' ? NaN : Number(a.noData) })));
  }

  /** Opens the current version of `id` (or the given version `meta` and its `layers`, as a server caches them). */
  static async open(store: Store, id: string, at?: { meta: DatasetMeta; layers: LayerMeta[] }): Promise<Tiles3dExport> {
    const meta = at?.meta ?? store.getDataset(id);
    if (!meta) throw new Error(`no dataset "${id}"`);
    const layers = at?.layers ?? store.listLayers(id).filter((l) => l.datasetDir === meta.dir);
    return new Tiles3dExport(await DatasetSource.open(store, meta, layers));
  }

  /** The same export opened from another's `files` (a worker thread: no store database). */
  static async openFiles(files: DatasetFiles): Promise<Tiles3dExport> {
    return new Tiles3dExport(await DatasetSource.openFiles(files));
  }

  /** Where this export's points are, for a worker thread to open them itself (`openFiles`). */
  get files(): DatasetFiles {
    return this.src.files;
  }

  /** Every node's tile box (its own box grown to hold its children's), in the frame. */
  private get boxes(): Map<string, Box> {
    if (this.tileBoxes) return this.tileBoxes;
    const boxes = new Map<string, Box>();
    // Deepest first, so each parent's box can take its children's.
    const nodes = [...this.src.nodes].sort((a, b) => b.level - a.level);
    for (const n of nodes) {
      const own = n.numPoints > 0 ? this.ownBoxOf(n.key) : undefined;
      const box = own ? { min: [...own.min], max: [...own.max] } : { min: [Infinity, Infinity, Infinity], max: [-Infinity, -Infinity, -Infinity] };
      for (let i = 0; i < 8; i++) {
        const c = (n.childMask >> i) & 1 ? boxes.get(n.key + i) : undefined;
        if (c) for (let k = 0; k < 3; k++) { box.min[k] = Math.min(box.min[k]!, c.min[k]!); box.max[k] = Math.max(box.max[k]!, c.max[k]!); }
      }
      if (Number.isFinite(box.min[0])) boxes.set(n.key, box);
    }
    return (this.tileBoxes = boxes);
  }

  private ownBoxOf(key: string): Box {
    let b = this.own.get(key);
    if (!b) this.own.set(key, (b = this.ownBox(this.byKey.get(key)!)));
    return b;
  }

  private ownBox(n: NodeRecord): Box {
    const s = new Float64Array(27 * 3);
    let j = 0;
    for (let a = 0; a < 3; a++) for (let b = 0; b < 3; b++) for (let c = 0; c < 3; c++) {
      s[j++] = n.min[0] + ((n.max[0] - n.min[0]) * a) / 2;
      s[j++] = n.min[1] + ((n.max[1] - n.min[1]) * b) / 2;
      s[j++] = n.min[2] + ((n.max[2] - n.min[2]) * c) / 2;
    }
    this.frame.toFrame(s);
    const min = [Infinity, Infinity, Infinity], max = [-Infinity, -Infinity, -Infinity];
    for (let i = 0; i < s.length; i += 3) for (let k = 0; k < 3; k++) { min[k] = Math.min(min[k]!, s[i + k]!); max[k] = Math.max(max[k]!, s[i + k]!); }
    // Padding: the sample misses a little of the curved outline (well under 1e-3 of the extent at LiDAR sizes).
    const pad = 0.01 + 1e-3 * Math.max(max[0]! - min[0]!, max[1]! - min[1]!, max[2]! - min[2]!);
    return { min: min.map((v) => v - pad), max: max.map((v) => v + pad) };
  }

  /** The centre (frame coordinates) of a node's tile box (children included). */
  centre(key: string): [number, number, number] {
    const b = this.boxes.get(key)!;
    return [0, 1, 2].map((k) => (b.min[k]! + b.max[k]!) / 2) as [number, number, number];
  }

  /**
   * A node's POSITION quantization step per frame axis: its own box's extent / 65535, not finer than the
   * stored coordinates' scale (in metres for an ENU frame: x/y/z in the CRS's unit).
   */
  step(key: string): [number, number, number] {
    const s = this.meta.scale, u = this.frame.heightUnit ?? 1;
    // The frame's east/north axes are the CRS's x/y turned by the meridian convergence: the coarser of the two.
    const h = Math.max(s[0], s[1]) * u;
    return quantizationStep(this.ownBoxOf(key), [h, h, s[2] * u]);
  }

  /** Nodes that get a content GLB. */
  contentKeys(): string[] {
    return this.src.nodes.filter((n) => n.numPoints > 0).map((n) => n.key);
  }

  hasContent(key: string): boolean {
    return (this.byKey.get(key)?.numPoints ?? 0) > 0;
  }

  /** tileset.json; `uri(key)` names each node's GLB (relative `tiles/<key>.glb` for files). */
  tileset(uri: (key: string) => string = (k) => `tiles/${k}.glb`): TilesetJson {
    const tile = (n: NodeRecord): TileJson => {
      const b = this.boxes.get(n.key)!;
      const c = [0, 1, 2].map((k) => (b.min[k]! + b.max[k]!) / 2);
      const h = [0, 1, 2].map((k) => Math.max((b.max[k]! - b.min[k]!) / 2, 1e-3));
      const kids: TileJson[] = [];
      for (let i = 0; i < 8; i++) {
        const ch = (n.childMask >> i) & 1 ? this.byKey.get(n.key + i) : undefined;
        if (ch && this.boxes.has(ch.key)) kids.push(tile(ch));
      }
      return {
        boundingVolume: { box: [c[0]!, c[1]!, c[2]!, h[0]!, 0, 0, 0, h[1]!, 0, 0, 0, h[2]!] },
        geometricError: n.geometricError,
        ...(n.numPoints > 0 ? { content: { uri: uri(n.key) } } : {}),
        ...(kids.length ? { children: kids } : {}),
        ...(n.numPoints > 0 ? { extras: { quantizationStep: this.step(n.key).map((v) => Number(v.toPrecision(6))) } } : {}),
      };
    };
    const root = this.byKey.get('r');
    if (!root || !this.boxes.has('r')) throw new Error(`dataset "${this.meta.id}" has no points to tile`);
    const t = tile(root);
    return {
      asset: {
        version: '1.1', generator: 'Vantage',
        extras: { dataset: this.meta.id, frame: this.frame.kind, ...(this.frame.note ? { note: this.frame.note } : {}), heights: 'the dataset\'s z as ellipsoidal height, in the unit of x/y (no geoid model)',
          positions: 'KHR_mesh_quantization: 16-bit per axis over the node\'s own box (its glTF node\'s translation and scale); step = box extent / 65535 per axis, never finer than the stored coordinates\' scale (tile extras.quantizationStep, east/north/up); a point is within half a step of the stored one' },
      },
      // The error if the tileset is not drawn at all (3D Tiles 1.1 §geometricError): the whole box, never less
      // than the root's own. The root node's alone is 0 for a one-node dataset, and a viewer (CesiumJS) then
      // never draws it, nor a big dataset once its root's spacing is under the SSE limit from afar.
      geometricError: Math.max(root.geometricError, 2 * Math.hypot(...t.boundingVolume.box.slice(3))),
      root: { ...t, refine: 'ADD', transform: this.frame.transform },
    };
  }

  /** One node's GLB (positions quantized over its own box, in the stored point order). */
  async glb(key: string): Promise<Buffer> {
    const n = this.byKey.get(key);
    if (!n || n.numPoints === 0) throw new Error(`dataset "${this.meta.id}" has no tile ${key}`);
    const c = await this.src.points(n);
    const m = this.meta;
    const xyz = new Float64Array(c.count * 3);
    for (let i = 0; i < c.count; i++) {
      xyz[i * 3] = c.X[i]! * m.scale[0] + m.offset[0];
      xyz[i * 3 + 1] = c.Y[i]! * m.scale[1] + m.offset[1];
      xyz[i * 3 + 2] = c.Z[i]! * m.scale[2] + m.offset[2];
    }
    this.frame.toFrame(xyz);
    const a = c.attributes;
    let rgb: Uint16Array | undefined;
    if (a.red && a.green && a.blue) {
      rgb = new Uint16Array(c.count * 3);
      for (let i = 0; i < c.count; i++) { rgb[i * 3] = Number(a.red[i]); rgb[i * 3 + 1] = Number(a.green[i]); rgb[i * 3 + 2] = Number(a.blue[i]); }
    }
    const attributes: GlbAttribute[] = [];
    if (a.classification) attributes.push({ id: 'classification', values: a.classification as ArrayLike<number>, type: 'u8', description: 'ASPRS class' });
    if (a.intensity) attributes.push({ id: 'intensity', values: a.intensity as ArrayLike<number>, type: 'u16' });
    for (const l of this.layerNames) {
      const cols = await this.src.layerColumns(l, n);
      for (const at of this.layerAttrs.filter((x) => x.layer === l)) {
        attributes.push({ id: metadataId(`${l}_${at.name}`), values: cols[at.name] as ArrayLike<number>, type: at.type, noData: at.noData, description: `layer ${l}, attribute ${at.name}` });
      }
    }
    await meshoptReady();
    return encodeGlb({ count: c.count, xyz, box: this.ownBoxOf(key), step: this.step(key), rgb, attributes });
  }

  /**
   * tileset.json and tiles/<key>.glb under `dir`; returns counts and timings (`tileMs`: each tile's
   * generation, in whichever thread made it). The GLBs are made in worker threads (`opts.workers`).
   */
  async writeDir(dir: string, onTile?: (done: number) => void, opts: WriteDirOptions = {}): Promise<{ tiles: number; points: number; bytes: number; tileMs: number[] }> {
    await fs.mkdir(path.join(dir, 'tiles'), { recursive: true });
    const ts = Buffer.from(JSON.stringify(this.tileset()));
    await fs.writeFile(path.join(dir, 'tileset.json'), ts);
    let bytes = ts.length, points = 0;
    const tileMs: number[] = [];
    const write = async (key: string, glb: Uint8Array, ms: number): Promise<void> => {
      await fs.writeFile(path.join(dir, 'tiles', `${key}.glb`), glb);
      tileMs.push(ms);
      bytes += glb.byteLength;
      points += this.byKey.get(key)!.numPoints;
      onTile?.(tileMs.length);
    };
    const keys = this.contentKeys();
    const batches = tileBatches(keys.map((k) => [k, this.byKey.get(k)!.numPoints]), opts.workers ?? os.availableParallelism());
    const workers = Math.min(opts.workers ?? os.availableParallelism(), batches.length);
    if (workers > 1) {
      await glbsInWorkers(this.files, batches, workers, write);
    } else {
      for (const k of keys) {
        const t0 = performance.now();
        const g = await this.glb(k);
        await write(k, g, performance.now() - t0);
      }
    }
    return { tiles: tileMs.length, points, bytes, tileMs };
  }

  close(): Promise<void> {
    return this.src.close();
  }
}
