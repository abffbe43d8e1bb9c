/**
 * raster.wasm against the projection rules of packages/panorama/src/projection.ts (the one home of the
 * maths; imported by path: @vantage/panorama depends on this package, not the other way round).
 */
import { execFileSync } from 'node:child_process';
import { existsSync } from 'node:fs';
import path from 'node:path';
import { beforeAll, describe, expect, it } from 'vitest';
import { PointRasterizer, type RasterFrame, type RasterView } from '../src/index.ts';
import { pixelAngle, projectPoint, type PanoramaView } from '../../panorama/src/projection.ts';
import { REPO_ROOT, rng } from './helpers.ts';

// Skip (with the reason) only when the kernel cannot be built here: no emscripten and no prebuilt
// raster.wasm. A build that fails for any other reason is a failure.
let unavailable: string | null = null;
try {
  execFileSync('bash', [path.join(REPO_ROOT, 'wasm/build.sh')], { cwd: REPO_ROOT, stdio: ['ignore', 'ignore', 'pipe'] });
} catch (err) {
  const status = (err as { status?: number }).status;
  if (status === 127 && !existsSync(path.join(REPO_ROOT, 'wasm/build/raster.wasm'))) unavailable = 'emscripten (emcc) is not installed and wasm/build/raster.wasm does not exist';
  else throw err;
}
if (unavailable) console.warn(`raster.test.ts skipped: raster.wasm cannot be built (${unavailable}); see wasm/build.sh`);

const ORIGIN: [number, number, number] = [652000, 5400000, 300];
const POS: [number, number, number] = [652010.375, 5400020.625, 301.7];
const RED = 0xff0000ff, GREEN = 0xff00ff00, BLUE = 0xffff0000;

function frame(view: Partial<RasterView>, f: Partial<RasterFrame> = {}): RasterFrame {
  return {
    view: { projection: 'equirect', width: 1024, height: 512, position: POS, heading: 0, ipd: 0.064, ...view },
    background: [10, 20, 30],
    shape: 'round',
    size: 1,
    edl: null,
    ...f,
  };
}

/** Points (real coordinates) as a batch relative to ORIGIN. */
function batch(points: [number, number, number][], colors: number[] | number, spacing = 1e-4, idBase = 0) {
  const positions = new Float32Array(points.length * 3);
  points.forEach((p, i) => {
    for (let k = 0; k < 3; k++) positions[3 * i + k] = p[k]! - ORIGIN[k]!;
  });
  const c = Uint32Array.from(points, (_, i) => (typeof colors === 'number' ? colors : colors[i]!));
  return { positions, colors: c, origin: ORIGIN, spacing, idBase };
}

/** The real position of batch point i as the kernel sees it (float32 relative coordinates). */
function realOf(b: ReturnType<typeof batch>, i: number): [number, number, number] {
  return [0, 1, 2].map((k) => b.positions[3 * i + k]! + ORIGIN[k]!) as [number, number, number];
}

function randomPoints(n: number, seed: number, box = 60): [number, number, number][] {
  const rand = rng(seed);
  return Array.from({ length: n }, () => [POS[0] + (rand() - 0.5) * box, POS[1] + (rand() - 0.5) * box, POS[2] + (rand() - 0.5) * box * 0.4]);
}

let raster: PointRasterizer;
beforeAll(async () => {
  if (!unavailable) raster = await PointRasterizer.create();
});

function render(f: RasterFrame, batches: ReturnType<typeof batch>[]) {
  raster.begin(f);
  for (const b of batches) raster.draw(b);
  return raster.finish();
}

const VIEWS: [string, Partial<RasterView>][] = [
  ['equirect', { projection: 'equirect', width: 1024, height: 512, heading: 33 }],
  ['ods', { projection: 'ods', width: 1200, height: 1200, heading: 301, ipd: 0.5 }],
  ['cube', { projection: 'cube', width: 1536, height: 1024, heading: 77 }],
];

describe.skipIf(!!unavailable)('PointRasterizer', () => {
  describe.each(VIEWS)('agrees with projectPoint (%s)', (_name, v) => {
    it('projects within 0.01 px of projectPoint, and the id buffer at that pixel returns the point', () => {
      const f = frame(v);
      const view = f.view as PanoramaView;
      const b = batch(randomPoints(400, 3), RED);
      const n = b.colors.length;
      raster.begin(f);
      const own = raster.project(b.positions, ORIGIN, b.spacing);
      raster.draw(b);
      const out = raster.finish();
      const W = view.width;
      let checked = 0;
      for (let i = 0; i < n; i++) {
        const want = projectPoint(view, realOf(b, i));
        want.forEach((q, e) => {
          const x = own[8 * i + 3 * e]!, y = own[8 * i + 3 * e + 1]!;
          const dx = Math.abs(x - q.x);
          expect(Math.min(dx, W - dx), `point ${i} x`).toBeLessThan(0.01);
          expect(Math.abs(y - q.y), `point ${i} y`).toBeLessThan(0.01);
          expect(Math.abs(own[8 * i + 3 * e + 2]! - q.depth) / q.depth).toBeLessThan(1e-5);
          // The pixel containing projectPoint's position (or, within 0.01 px of a pixel edge, its
          // neighbour) holds this point's id, or a nearer point's.
          const cands = new Set<number>();
          for (const ex of [-0.01, 0, 0.01]) for (const ey of [-0.01, 0, 0.01]) {
            const px = ((Math.floor(q.x + ex) % W) + W) % W, py = Math.min(view.height - 1, Math.max(0, Math.floor(q.y + ey)));
            cands.add(py * W + px);
          }
          const ids = [...cands].map((k) => out.id[k]!);
          if (ids.includes(i + 1)) checked++;
          else for (const k of cands) if (out.id[k]) expect(out.depth[k]!, `point ${i}: pixel held by a farther point`).toBeLessThanOrEqual(q.depth * (1 + 1e-6));
        });
      }
      expect(checked).toBeGreaterThan(0.9 * n * (view.projection === 'ods' ? 2 : 1));
    });
  });

  it.each(VIEWS.slice(0, 2))('draws each splat exactly on the box of its own projection (SIMD draw = scalar project, %s)', (_name, v) => {
    const f = frame(v, { shape: 'square' });
    const { width: W, height: H, projection } = f.view;
    const b = batch(randomPoints(300, 17, 200), RED, 0.05);
    raster.begin(f);
    const own = raster.project(b.positions, ORIGIN, b.spacing);
    raster.draw(b);
    const out = raster.finish();
    const fr = Math.fround, eh = projection === 'ods' ? H / 2 : H;
    const where = new Map<number, number[]>();
    out.id.forEach((id, k) => id && (where.get(id) ?? where.set(id, []).get(id)!).push(k));
    let exact = 0;
    for (let i = 0; i < 300; i++) {
      const box = new Set<number>();
      for (let e = 0; e < (projection === 'ods' ? 2 : 1); e++) {
        const x = own[8 * i + 3 * e]!, y = own[8 * i + 3 * e + 1]!, hwx = own[8 * i + 6]!, hwy = own[8 * i + 7]!;
        if (Number.isNaN(x)) continue;
        const top = e * eh;
        const j0 = Math.max(top, Math.floor(fr(fr(y - hwy) + 0.5))), j1 = Math.min(top + eh - 1, Math.floor(fr(fr(y + hwy) - 0.5)));
        let i0 = Math.floor(fr(fr(x - hwx) + 0.5)), i1 = Math.floor(fr(fr(x + hwx) - 0.5));
        if (i1 - i0 + 1 >= W) (i0 = 0), (i1 = W - 1);
        for (let j = j0; j <= j1; j++) for (let c = i0; c <= i1; c++) box.add(j * W + ((c % W) + W) % W);
      }
      const got = where.get(i + 1) ?? [];
      for (const k of got) expect(box.has(k), `point ${i}: pixel ${k} outside its box`).toBe(true);
      for (const k of box) if (out.id[k] !== i + 1) expect(out.depth[k]!, `point ${i}: pixel ${k} held by a farther point`).toBeLessThanOrEqual(own[8 * i + 2]!);
      if (got.length === box.size) exact++;
    }
    expect(exact).toBeGreaterThan(250);
  });

  it('splat diameter follows size · spacing / (depth · pixelAngle), clamped to [1, maxSplat]', () => {
    const v = { projection: 'equirect' as const, width: 2048, height: 1024, heading: 0 };
    const pa = pixelAngle({ ...v, position: POS, ipd: 0 });
    const extent = (depth: number, spacing: number, extra: Partial<RasterFrame> = {}) => {
      const out = render(frame(v, { shape: 'square', ...extra }), [batch([[POS[0], POS[1] + depth, POS[2]]], RED, spacing)]);
      const rows = new Set<number>(), cols = new Set<number>();
      out.id.forEach((id, k) => {
        if (id) rows.add(Math.floor(k / 2048)), cols.add(k % 2048);
      });
      return { rows: rows.size, cols: cols.size };
    };
    for (const [depth, spacing] of [[10, 0.1], [20, 0.1], [10, 0.25], [40, 0.9]] as const) {
      const d = spacing / (depth * pa);
      const e = extent(depth, spacing);
      expect(Math.abs(e.rows - d), `depth ${depth} spacing ${spacing}: ${e.rows} rows for ${d}`).toBeLessThanOrEqual(1);
      expect(Math.abs(e.cols - d)).toBeLessThanOrEqual(1); // on the horizon: no widening
      const e2 = extent(depth, spacing, { size: 2 });
      expect(Math.abs(e2.rows - 2 * d)).toBeLessThanOrEqual(1);
    }
    expect(extent(10, 5)).toEqual({ rows: 32, cols: 32 }); // maxSplat default 32
    expect(extent(10, 5, { maxSplat: 7 })).toEqual({ rows: 7, cols: 7 });
    expect(extent(100, 1e-6)).toEqual({ rows: 1, cols: 1 }); // at least one pixel
  });

  it('widens splats by 1/cos(el) in equirect and wraps them around the left/right edge', () => {
    const v = { projection: 'equirect' as const, width: 2048, height: 1024, heading: 0 };
    const pa = pixelAngle({ ...v, position: POS, ipd: 0 });
    // 60° up, 20 m away: 2× wider than tall. Behind the viewer: split over both edges.
    const d = 20, el = Math.PI / 3, spacing = 10 * d * pa;
    const p: [number, number, number] = [POS[0], POS[1] - d * Math.cos(el), POS[2] + d * Math.sin(el)];
    const out = render(frame(v, { shape: 'square' }), [batch([p], RED, spacing)]);
    const rows = new Set<number>(), cols = new Set<number>();
    out.id.forEach((id, k) => {
      if (id) rows.add(Math.floor(k / 2048)), cols.add(k % 2048);
    });
    expect(Math.abs(rows.size - 10)).toBeLessThanOrEqual(1);
    expect(Math.abs(cols.size - 20)).toBeLessThanOrEqual(1);
    expect(cols.has(0) && cols.has(2047)).toBe(true);
    expect([...cols].every((c) => c < 12 || c > 2036)).toBe(true);
  });

  it('round splats are discs, square ones fill the box', () => {
    const v = { projection: 'equirect' as const, width: 2048, height: 1024, heading: 0 };
    const spacing = 16 * 10 * pixelAngle({ ...v, position: POS, ipd: 0 });
    const count = (shape: 'round' | 'square') => render(frame(v, { shape }), [batch([[POS[0], POS[1] + 10, POS[2]]], RED, spacing)]).id.filter((i) => i).length;
    const sq = count('square'), rd = count('round');
    expect(Math.abs(sq - 256)).toBeLessThanOrEqual(33);
    expect(Math.abs(rd / sq - Math.PI / 4)).toBeLessThan(0.06);
  });

  describe.each(VIEWS)('region splits (%s)', (_name, v) => {
    it('renders each region bit-identically to the full render, EDL included', () => {
      const rand = rng(11);
      const bs = [0, 1, 2, 3].map((k) => batch(randomPoints(3000, 20 + k, 40), Array.from({ length: 3000 }, () => 0xff000000 | Math.floor(rand() * 0xffffff)), 0.02 + 0.05 * k, k * 3000));
      for (const [shape, radius] of [['round', 1.4], ['square', 2.6]] as const) {
        const f = frame(v, { shape, edl: { strength: 1, radius } });
        const H = f.view.height;
        const full = render(f, bs);
        const cuts = [0, 1, Math.floor(H / 3) + 1, H / 2, H / 2 + 1, H - 2, H];
        const parts = cuts.slice(1).map((y1, i) => render({ ...f, region: { y0: cuts[i]!, y1 } }, [...bs].reverse()));
        const cat = <T extends Uint8Array | Float32Array | Uint32Array>(xs: T[], ctor: { new (n: number): T }) => {
          const o = new ctor(xs.reduce((s, x) => s + x.length, 0));
          let off = 0;
          for (const x of xs) o.set(x as never, off), (off += x.length);
          return o;
        };
        expect(Buffer.from(cat(parts.map((p) => p.color), Uint8Array)).equals(Buffer.from(full.color))).toBe(true);
        expect(Buffer.from(cat(parts.map((p) => p.depth), Float32Array).buffer).equals(Buffer.from(full.depth.buffer))).toBe(true);
        expect(Buffer.from(cat(parts.map((p) => p.id), Uint32Array).buffer).equals(Buffer.from(full.id.buffer))).toBe(true);
        expect(full.id.filter((i) => i).length).toBeGreaterThan(1000);
        parts.forEach((p, i) => expect([p.y0, p.y1]).toEqual([cuts[i], cuts[i + 1]]));
        // finish(into): each region written straight into whole-image buffers gives the full render too.
        const W = f.view.width;
        const into = { color: new Uint8Array(W * H * 3).fill(7), depth: new Float32Array(W * H).fill(-1), id: new Uint32Array(W * H).fill(9) };
        cuts.slice(1).forEach((y1, i) => {
          raster.begin({ ...f, region: { y0: cuts[i]!, y1 } });
          for (const b of bs) raster.draw(b);
          const r = raster.finish(into);
          expect(r.id.length).toBe(W * (y1 - cuts[i]!));
          expect(r.id.buffer).toBe(into.id.buffer);
        });
        expect(Buffer.from(into.color).equals(Buffer.from(full.color))).toBe(true);
        expect(Buffer.from(into.depth.buffer).equals(Buffer.from(full.depth.buffer))).toBe(true);
        expect(Buffer.from(into.id.buffer).equals(Buffer.from(full.id.buffer))).toBe(true);
      }
    });
  });

  describe.each(VIEWS)('EDL against the shader formula (%s)', (_name, v) => {
    it.each([1.4, 2.6])('matches apps/web/src/edl.ts applied to the unshaded render (radius %s)', (radius) => {
      const rand = rng(5);
      const pts = randomPoints(20000, 50, 30);
      const bs = [batch(pts, Array.from(pts, () => (0xff000000 | Math.floor(rand() * 0xffffff)) >>> 0), 0.08)];
      const f = frame(v, { background: [40, 50, 60] });
      const { width: W, height: H, projection } = f.view;
      const plain = render(f, bs);
      const strength = 0.7;
      const shaded = render({ ...f, edl: { strength, radius } }, bs);
      expect(Buffer.from(shaded.depth.buffer).equals(Buffer.from(plain.depth.buffer))).toBe(true);
      const logDepth = (k: number) => (plain.depth[k] ? Math.max(Math.log2(plain.depth[k]!), 1e-4) : 0);
      const offs = Array.from({ length: 8 }, (_, i) => [Math.floor(0.5 + Math.cos(i * 0.785398) * radius), Math.floor(0.5 + Math.sin(i * 0.785398) * radius)] as const);
      const F = W / 3, band = projection === 'ods' ? H / 2 : projection === 'cube' ? F : H;
      let worst = 0, darkened = 0;
      for (let y = 0; y < H; y++)
        for (let x = 0; x < W; x++) {
          const c = logDepth(y * W + x);
          let sum = 0;
          for (const [dx, dy] of offs) {
            const lo = Math.floor(y / band) * band, ny = Math.min(lo + band - 1, Math.max(lo, y + dy));
            let nx = x + dx;
            if (projection === 'cube') {
              const fl = Math.floor(x / F) * F;
              nx = Math.min(fl + F - 1, Math.max(fl, nx));
            } else nx = ((nx % W) + W) % W;
            const n = logDepth(ny * W + nx);
            if (n !== 0) sum += c === 0 ? 100 : Math.max(0, c - n);
          }
          const shade = Math.exp(-(sum / 8) * 300 * strength);
          if (shade < 0.99) darkened++;
          for (let ch = 0; ch < 3; ch++) {
            const want = plain.color[3 * (y * W + x) + ch]! * shade;
            worst = Math.max(worst, Math.abs(shaded.color[3 * (y * W + x) + ch]! - want));
          }
        }
      expect(worst).toBeLessThanOrEqual(0.55); // rounding to a byte (0.5) plus the fast log2/exp
      expect(darkened).toBeGreaterThan(1000);
    });
  });

  describe('EDL', () => {
    // A shell of points at one distance (constant depth: "flat" for EDL, which sees log depth) and a
    // nearer patch in front of part of it.
    const v = { projection: 'equirect' as const, width: 720, height: 360, heading: 0 };
    const shell = (radius: number, az0: number, az1: number, el0: number, el1: number, step = 0.25) => {
      const pts: [number, number, number][] = [];
      for (let az = az0; az <= az1; az += step)
        for (let el = el0; el <= el1; el += step) {
          const a = (az * Math.PI) / 180, e = (el * Math.PI) / 180;
          pts.push([POS[0] + radius * Math.sin(a) * Math.cos(e), POS[1] + radius * Math.cos(a) * Math.cos(e), POS[2] + radius * Math.sin(e)]);
        }
      return pts;
    };
    const at = (out: { color: Uint8Array }, az: number, el: number) => {
      const x = Math.floor((az / 360 + 0.5) * 720), y = Math.floor((0.5 - el / 180) * 360);
      return [...out.color.subarray(3 * (y * 720 + x), 3 * (y * 720 + x) + 3)];
    };
    const pa = pixelAngle({ ...v, position: POS, ipd: 0 });

    it('is 1.0 on a flat wall and darkens the far side of a depth edge', () => {
      const far = batch(shell(30, -40, 40, -20, 20), 0xff8090a0, 3 * 30 * pa);
      const near = batch(shell(10, -10, 10, -10, 10), 0xff406080, 3 * 10 * pa, 1e6);
      const edl = { strength: 1, radius: 1.4 };
      const flat = render(frame(v, { edl }), [far]);
      expect(at(flat, 20, 5)).toEqual([0xa0, 0x90, 0x80]); // exactly the point colour: shade 1
      const edge = render(frame(v, { edl }), [far, near]);
      expect(at(edge, 0, 0)).toEqual([0x80, 0x60, 0x40]); // inside the near patch: unshaded
      expect(at(edge, 30, 0)).toEqual([0xa0, 0x90, 0x80]); // far wall away from the edge: unshaded
      // The far wall's pixels next to the near patch's right edge (az ≈ 10.5°) are darkened.
      const y = 180, xEdge = Math.floor((10.6 / 360 + 0.5) * 720);
      let darkened = 0;
      for (let x = xEdge - 2; x <= xEdge + 3; x++) {
        const r = edge.color[3 * (y * 720 + x)]!;
        if (edge.depth[y * 720 + x]! > 20 && r < 0xa0) darkened++;
      }
      expect(darkened).toBeGreaterThan(0);
      // Strength 0: no shading anywhere.
      const off = render(frame(v, { edl: { strength: 0, radius: 1.4 } }), [far, near]);
      const plain = render(frame(v), [far, near]);
      expect(Buffer.from(off.color).equals(Buffer.from(plain.color))).toBe(true);
    });

    it('outlines points on the background like the shader (an empty centre counts 100 per drawn neighbour)', () => {
      const out = render(frame(v, { edl: { strength: 1, radius: 1.4 }, background: [200, 200, 200] }), [batch([[POS[0], POS[1] + 10, POS[2]]], RED)]);
      // The pixel right of the point: an empty centre next to a drawn pixel: exp(−(100/8)·300) ≈ 0.
      const x = 360, y = 180;
      expect(out.id[y * 720 + x]).toBe(1);
      expect([...out.color.subarray(3 * (y * 720 + x + 1), 3 * (y * 720 + x + 1) + 3)]).toEqual([0, 0, 0]);
      expect([...out.color.subarray(3 * (y * 720 + x + 5), 3 * (y * 720 + x + 5) + 3)]).toEqual([200, 200, 200]);
    });

    it('wraps horizontally in equirect', () => {
      // A point whose pixel is the last column: the first column (its neighbour across the seam) is outlined.
      const az = 179.9;
      const out = render(frame(v, { edl: { strength: 1, radius: 1.4 }, background: [200, 200, 200] }), [batch([[POS[0] + 10 * Math.sin((az * Math.PI) / 180), POS[1] + 10 * Math.cos((az * Math.PI) / 180), POS[2]]], RED)]);
      expect(out.id[180 * 720 + 719]).toBe(1);
      expect(out.color[3 * (180 * 720)]).toBe(0);
    });
  });

  it('ods with IPD 0 renders both eyes identically (EDL included)', () => {
    const f = frame({ projection: 'ods', width: 800, height: 800, heading: 12, ipd: 0 }, { edl: { strength: 1, radius: 1.4 } });
    const out = render(f, [batch(randomPoints(5000, 31, 40), RED, 0.05)]);
    const half = 800 * 400;
    expect(Buffer.from(out.id.subarray(0, half)).equals(Buffer.from(out.id.subarray(half)))).toBe(true);
    expect(Buffer.from(out.depth.subarray(0, half)).equals(Buffer.from(out.depth.subarray(half)))).toBe(true);
    expect(Buffer.from(out.color.subarray(0, 3 * half)).equals(Buffer.from(out.color.subarray(3 * half)))).toBe(true);
    expect(out.id.subarray(0, half).some((i) => i)).toBe(true);
    // …and each eye is the mono equirect of its half.
    const mono = render(frame({ projection: 'equirect', width: 800, height: 400, heading: 12 }, { edl: { strength: 1, radius: 1.4 } }), [batch(randomPoints(5000, 31, 40), RED, 0.05)]);
    expect(Buffer.from(mono.id).equals(Buffer.from(out.id.subarray(0, half)))).toBe(true);
  });

  it('never lets one ods eye bleed into the other (splats and EDL)', () => {
    const v = { projection: 'ods' as const, width: 720, height: 720, heading: 0, ipd: 0.064 };
    // Big splats just above the nadir: the bottom rows of the left eye; the top rows of the right eye
    // (its zenith) have no points.
    const pts = Array.from({ length: 36 }, (_, i): [number, number, number] => [POS[0] + 0.1 * Math.sin(i / 5.7), POS[1] + 0.1 * Math.cos(i / 5.7), POS[2] - 20]);
    const out = render(frame(v, { edl: { strength: 1, radius: 1.4 }, background: [200, 200, 200] }), [batch(pts, RED, 0.5)]);
    const row = (y: number) => out.id.subarray(y * 720, (y + 1) * 720);
    expect(row(359).some((i) => i)).toBe(true); // the left eye's last row is drawn
    for (let y = 360; y < 380; y++) {
      expect(row(y).every((i) => i === 0), `right eye row ${y}`).toBe(true);
      expect(out.color.subarray(3 * y * 720, 3 * (y + 1) * 720).every((c) => c === 200), `right eye row ${y} shaded`).toBe(true);
    }
    expect(row(719).some((i) => i)).toBe(true); // the right eye's own nadir
  });

  it('never lets a cube face bleed into its grid neighbour (splats and EDL)', () => {
    const F = 256, v = { projection: 'cube' as const, width: 3 * F, height: 2 * F, heading: 0 };
    // Big splats at the bottom edge of the front face: the left face below it in the grid is another
    // direction entirely and must stay empty there.
    const pts = Array.from({ length: 20 }, (_, i): [number, number, number] => [POS[0] - 5 + i * 0.5, POS[1] + 10, POS[2] - 9.98]);
    const out = render(frame(v, { edl: { strength: 1, radius: 1.4 }, background: [200, 200, 200] }), [batch(pts, RED, 0.5)]);
    const W = 3 * F;
    expect(out.id.subarray((F - 1) * W, (F - 1) * W + F).some((i) => i)).toBe(true);
    for (let y = F; y < F + 10; y++)
      for (let x = 0; x < F; x++) {
        expect(out.id[y * W + x]).toBe(0);
        expect(out.color[3 * (y * W + x)]).toBe(200);
      }
  });

  it('skips hidden points (alpha 0)', () => {
    const pts = randomPoints(500, 9);
    const colors = pts.map((_, i) => (i % 2 ? RED : 0x00ffffff));
    const out = render(frame({}), [batch(pts, colors)]);
    const ids = new Set(out.id);
    expect([...ids].some((id) => id && id % 2 === 0)).toBe(true); // odd indices (even ids) drawn
    expect([...ids].every((id) => id === 0 || id % 2 === 0)).toBe(true);
  });

  it('nearer point wins whatever the order; equal depth: the lower id', () => {
    const near: [number, number, number] = [POS[0], POS[1] + 10, POS[2]], far: [number, number, number] = [POS[0], POS[1] + 20, POS[2]];
    const k = 256 * 1024 + 512;
    for (const order of [0, 1]) {
      const a = batch([far], RED, 1e-4, 0), b = batch([near], GREEN, 1e-4, 5);
      const out = render(frame({}), order ? [a, b] : [b, a]);
      expect(out.id[k]).toBe(6), expect(out.color[3 * k + 1]).toBe(255), expect(out.depth[k]).toBeCloseTo(10, 4);
      const c = batch([near], BLUE, 1e-4, 41), d = batch([near], RED, 1e-4, 7);
      const tie = render(frame({}), order ? [c, d] : [d, c]);
      expect(tie.id[k]).toBe(8), expect(tie.color[3 * k]).toBe(255);
    }
    const empty = render(frame({}), []);
    expect(empty.depth[k]).toBe(0), expect(empty.id[k]).toBe(0), expect([...empty.color.subarray(0, 3)]).toEqual([10, 20, 30]);
  });

  it.each(VIEWS)('does not draw non-finite positions (%s)', (_name, v) => {
    const pts = randomPoints(64, 41);
    const b = batch(pts, RED);
    // NaN, +∞ and −∞ in each of x, y, z (before the fix, infinite points were drawn with depth ∞).
    for (let i = 0; i < 64; i += 3) b.positions[3 * i + ((i / 3) % 3)] = [Number.NaN, Infinity, -Infinity][Math.floor(i / 9) % 3]!;
    b.positions[3 * 63 + 2] = Number.NaN; // a scalar-tail point too
    const out = render(frame(v, { edl: { strength: 1, radius: 1.4 } }), [b]);
    const ids = new Set(out.id);
    for (let i = 0; i < 64; i += 3) expect(ids.has(i + 1)).toBe(false);
    expect(ids.has(64)).toBe(false);
    expect(ids.size).toBeGreaterThan(20);
  });

  it.each(VIEWS)('sizes each point by its spacing code as a batch of that spacing would (%s)', (_name, v) => {
    const rand = rng(23);
    const pts = randomPoints(500, 29, 30);
    const spacings = Float32Array.from([0.02, 0.08, 0.3, 0.005]);
    // Code 9 is past the table: the batch's own spacing (0.15).
    const codes = Uint8Array.from(pts, () => [0, 1, 2, 3, 9][Math.floor(rand() * 5)]!);
    const b = { ...batch(pts, RED, 0.15), sizes: { codes, spacings } };
    for (const shape of ['round', 'square'] as const) {
      const f = frame(v, { shape, edl: { strength: 1, radius: 1.4 } });
      const coded = render(f, [b]);
      // The same points one batch each, with the spacing their code names (same ids).
      const single = render(f, pts.map((p, i) => batch([p], RED, codes[i]! < 4 ? spacings[codes[i]!]! : 0.15, i)));
      expect(Buffer.from(coded.id.buffer).equals(Buffer.from(single.id.buffer))).toBe(true);
      expect(Buffer.from(coded.color).equals(Buffer.from(single.color))).toBe(true);
      // ... and not what the batch's own spacing gives.
      const plain = render(f, [batch(pts, RED, 0.15)]);
      expect(Buffer.from(plain.id.buffer).equals(Buffer.from(coded.id.buffer))).toBe(false);
    }
  });

  it('refuses bad frames and batches with the field named', () => {
    expect(() => raster.begin(frame({ projection: 'ods', height: 513 }))).toThrow(/view.height/);
    expect(() => raster.begin(frame({ projection: 'cube', width: 1000, height: 600 }))).toThrow(/cube/);
    expect(() => raster.begin(frame({}, { region: { y0: 10, y1: 10 } }))).toThrow(/region/);
    expect(() => raster.begin(frame({}, { size: 0 }))).toThrow(/size/);
    expect(() => raster.begin(frame({}, { maxSplat: 257 }))).toThrow(/maxSplat/);
    expect(() => raster.begin(frame({}, { edl: { strength: 1, radius: 1000 } }))).toThrow(/edl.radius/);
    expect(() => raster.begin(frame({ heading: Number.NaN }))).toThrow(/view.heading/);
    raster.begin(frame({}));
    expect(() => raster.draw({ ...batch([POS], RED), colors: new Uint32Array(2) })).toThrow(/colors/);
    expect(() => raster.draw({ ...batch([POS], RED), spacing: -1 })).toThrow(/spacing/);
    expect(() => raster.draw({ ...batch([POS], RED), idBase: 0xffffffff })).toThrow(/idBase/);
    expect(() => raster.draw({ ...batch([POS], RED), sizes: { codes: new Uint8Array(2), spacings: new Float32Array(1) } })).toThrow(/sizes.codes/);
    expect(() => raster.draw({ ...batch([POS], RED), sizes: { codes: new Uint8Array(1), spacings: Float32Array.of(NaN) } })).toThrow(/sizes.spacings/);
    expect(() => raster.finish({ color: new Uint8Array(3), depth: new Float32Array(1), id: new Uint32Array(1) })).toThrow(/into.color/);
    raster.finish();
    expect(() => raster.finish()).toThrow(/before begin/);
  });
});
