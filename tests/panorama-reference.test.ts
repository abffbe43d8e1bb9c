/**
 * A server-rendered panorama against the thick client's projection (issue 16, Tests: "a rendered panorama of a
 * generated scene is compared with a reference image rendered by the thick client's projection from the same
 * position (per-pixel tolerance, stated)").
 *
 * The scene: a generated site (ground, buildings, trees; 150 k points on 50 m × 50 m) ingested into a temporary
 * store. PanoramaRenderer draws cube maps (from 1.7 m and 12 m over the ground at the centre) and an equirect,
 * with square splats that are all 1 px (size 1e-6: every splat is at its 1 px minimum), no EDL and a budget above
 * the scene's point count, coloured by classification. The reference takes exactly the points the renderer drew
 * (its batches: node and count, read back from the store) and projects each with three.js: for every cube face a
 * PerspectiveCamera (fov 90°, aspect 1) at the position, oriented by the face's (look, image-up) of the cube
 * rules (common16.md; three.js lookAt gives image-right = look × up, which is the rules' right),
 * `Vector3.project` to NDC, 1 px per point (the pixel containing it), a z-buffer; the equirect's front
 * (|azimuth| ≤ 60°, |elevation| ≤ 30°) by the thick client's camera frame (the front camera's view matrix:
 * x right, y up, −z forward) turned into azimuth/elevation, with the splat widened to 1/cos(el) columns as the
 * agreed raster rule says for equirect. Colours: the ASPRS palette of @vantage/styles (classTable), the thick
 * client's classification colours.
 *
 * Tolerance (per pixel, exact colour): the number of covered pixels agrees within 1 %, and at least 99 % of the
 * pixels covered in both have the same colour; against the reference with the agreed depth rule (distance from
 * the eye) at least 99 % also hold the same point (id buffer). Measured when written: coverage equal to ±1
 * pixel of 20 k–76 k, colour equal in 99.98–100 %, the same point in 99.93–100 %. The rest differ where two
 * computations of the same number round apart: a point within ~1e-4 px of a pixel edge (the renderer works in
 * float32 relative to a node centre with a polynomial atan2, three.js in float64 matrices) lands in the
 * neighbouring pixel; a point exactly on a face edge belongs to one face by the tie rule and to both frusta in
 * three.js. With WebGL's depth (NDC z: distance along the face's axis, not from the eye) 1–2 % of the pixels
 * keep another point of the same pixel (two points in one pixel order differently under the two measures when
 * their directions differ within it), so the same-point check uses the radial reference; colours still agree.
 */
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import * as THREE from 'three';
import { afterAll, beforeAll, describe, expect, it } from 'vitest';
import { createPointWriter } from '@vantage/las';
import { ingest } from '@vantage/lod';
import { describeScene, generateScene } from '@vantage/scene';
import { Store, type DatasetMeta } from '@vantage/store';
import { classTable } from '@vantage/styles';
import { PanoramaRenderer, type PanoramaDataset, type RenderRequest, type Rendered } from '@vantage/panorama';
import { cubeFaceAxes } from '@vantage/panorama/projection';

const tmp = fs.mkdtempSync(path.join(os.tmpdir(), 'vantage-pano-ref-'));
const storeDir = path.join(tmp, 'store');
let store: Store;
let meta: DatasetMeta;
let renderer: PanoramaRenderer;
let ground: number;
const PALETTE = classTable();

beforeAll(async () => {
  // 150 k points on 50 m × 50 m (60 pts/m²): dense enough that every face, the down face from 12 m up too,
  // holds thousands of 1 px splats.
  const opts = { points: 150_000, seed: 16, extent: 50 };
  const sc = describeScene(opts);
  const scene = path.join(tmp, 'scene.las');
  const w = await createPointWriter(scene, { pointFormat: sc.pointFormat, version: '1.4', scale: sc.scale, offset: sc.offset, crs: { ...sc.crs, source: 'wkt' } });
  for (const c of generateScene(opts)) await w.writeChunk(c);
  await w.close();
  // Small leaves, so that the LOD tree has several levels and the renderer draws many nodes.
  await ingest(storeDir, [scene], { id: 'site', maxLeafPoints: 4_000, workers: 1 });
  store = Store.open(storeDir, { create: false });
  meta = store.getDataset('site')!;
  // 1.7 m over the ground near the centre: the lowest points within 3 m of it (ground), from every node.
  const cx = (meta.min[0] + meta.max[0]) / 2, cy = (meta.min[1] + meta.max[1]) / 2;
  const zs: number[] = [];
  for (const node of store.nodes('site')) {
    for (const p of nodePoints(node.key)) if (Math.hypot(p.x - cx, p.y - cy) < 3) zs.push(p.z);
  }
  zs.sort((a, b) => a - b);
  ground = zs[Math.floor(zs.length * 0.05)];
  renderer = new PanoramaRenderer(store, { workers: 1 });
}, 120_000);

afterAll(async () => {
  await renderer?.close();
  store?.close();
  fs.rmSync(tmp, { recursive: true, force: true });
});

/** One node's points: real coordinates (float64) and the class palette's colour. */
function nodePoints(key: string): { x: number; y: number; z: number; rgb: [number, number, number] }[] {
  const node = store.nodes('site').find((n) => n.key === key)!;
  const p = store.readNodePoints('site', node);
  const cls = p.attributes.classification as Uint8Array;
  const out = [];
  for (let i = 0; i < p.count; i++) {
    const c = cls[i] * 4;
    out.push({
      x: p.X[i] * meta.scale[0] + meta.offset[0], y: p.Y[i] * meta.scale[1] + meta.offset[1], z: p.Z[i] * meta.scale[2] + meta.offset[2],
      rgb: [PALETTE[c], PALETTE[c + 1], PALETTE[c + 2]] as [number, number, number],
    });
  }
  return out;
}

/** The points the renderer drew (its batches), in id order (point k has id k + 1). */
function drawnPoints(r: Rendered): { x: number; y: number; z: number; rgb: [number, number, number] }[] {
  const out = [];
  for (const b of r.batches) out.push(...nodePoints(b.node).slice(0, b.count));
  return out;
}

function request(view: Pick<RenderRequest, 'projection' | 'width' | 'height' | 'heading' | 'position'>): RenderRequest {
  const ds: PanoramaDataset = { meta, layers: [] };
  return {
    ...view, ipd: 0, datasets: [ds],
    style: { style: 'classification', ramp: 'viridis', hidden: [] },
    // size 1e-6: size·spacing/(depth·pixelAngle) is far below 1 for every point, so every splat is 1 px.
    shape: 'square', size: 1e-6, edl: null,
    budget: meta.pointCount + 1, background: [0, 0, 0],
  };
}

/** A reference image: RGB8, the z-buffer and the winning point's id (its index in drawnPoints + 1). */
class RefImage {
  readonly color: Uint8Array; readonly depth: Float64Array; readonly id: Uint32Array;
  constructor(readonly width: number, readonly height: number) {
    this.color = new Uint8Array(width * height * 3);
    this.depth = new Float64Array(width * height).fill(Infinity);
    this.id = new Uint32Array(width * height);
  }
  /** Nearest wins; equal depth keeps the earlier point (the renderer's lower id). */
  plot(i: number, j: number, depth: number, rgb: [number, number, number], id: number): void {
    if (i < 0 || j < 0 || i >= this.width || j >= this.height) return;
    const p = j * this.width + i;
    if (!(depth < this.depth[p])) return;
    this.depth[p] = depth;
    this.id[p] = id;
    this.color.set(rgb, p * 3);
  }
}

interface Agreement { coveredRendered: number; coveredReference: number; both: number; sameColour: number; samePoint: number }

/** Pixel by pixel over a region (x0..x1, y0..y1 exclusive ends) of both images. */
function compare(r: Rendered, ref: RefImage, x0: number, y0: number, x1: number, y1: number): Agreement {
  const a: Agreement = { coveredRendered: 0, coveredReference: 0, both: 0, sameColour: 0, samePoint: 0 };
  const W = r.view.width;
  for (let j = y0; j < y1; j++) {
    for (let i = x0; i < x1; i++) {
      const p = j * W + i;
      const inR = r.depth[p] > 0, inRef = ref.depth[p] < Infinity;
      if (inR) a.coveredRendered++;
      if (inRef) a.coveredReference++;
      if (inR && inRef) {
        a.both++;
        if (r.id[p] === ref.id[p]) a.samePoint++;
        if (r.color[3 * p] === ref.color[3 * p] && r.color[3 * p + 1] === ref.color[3 * p + 1] && r.color[3 * p + 2] === ref.color[3 * p + 2]) a.sameColour++;
      }
    }
  }
  return a;
}

/** samePoint: also ask the id buffer to name the reference's winner (not only the same colour: classes repeat colours). */
function expectAgreement(a: Agreement, what: string, samePoint: boolean): void {
  // Enough of the scene in view that 1 % means something (a few hundred pixels at least).
  expect(a.coveredReference, `${what}: covered pixels of the reference`).toBeGreaterThan(2_000);
  expect(Math.abs(a.coveredRendered - a.coveredReference) / a.coveredReference, `${what}: coverage ${a.coveredRendered} vs ${a.coveredReference}`).toBeLessThanOrEqual(0.01);
  expect(a.sameColour / a.both, `${what}: equal colour in ${a.sameColour} of ${a.both} pixels covered in both`).toBeGreaterThanOrEqual(0.99);
  if (samePoint) expect(a.samePoint / a.both, `${what}: the same point in ${a.samePoint} of ${a.both} pixels covered in both`).toBeGreaterThanOrEqual(0.99);
}

describe('panorama vs the thick client projection (three.js)', () => {
  const F = 256;
  // At eye height looking north, and 12 m up turned off the grid axes (the down face then sees most of the site).
  for (const [heading, eye] of [[0, 1.7], [37.5, 12]]) {
    it(`cube faces at heading ${heading}°, ${eye} m over the ground, match PerspectiveCamera(90, 1) views`, async () => {
      const position: [number, number, number] = [(meta.min[0] + meta.max[0]) / 2, (meta.min[1] + meta.max[1]) / 2, ground + eye];
      const r = await renderer.render(request({ projection: 'cube', width: 3 * F, height: 2 * F, heading, position }));
      const pts = drawnPoints(r);
      expect(pts.length).toBe(r.stats.points);
      const cells: [number, number][] = [[0, 0], [1, 0], [2, 0], [0, 1], [1, 1], [2, 1]];
      const axes = cubeFaceAxes(heading);
      // gl: WebGL's depth test (NDC z, i.e. distance along the face's axis), the thick client's picture;
      // radial: the same projection with the agreed cube depth (distance from the position), so the very
      // point the renderer kept must win (two points in one pixel can order differently under the two).
      const gl = new RefImage(3 * F, 2 * F), radial = new RefImage(3 * F, 2 * F);
      const cam = new THREE.PerspectiveCamera(90, 1, 0.01, 10_000);
      const v = new THREE.Vector3();
      for (let f = 0; f < 6; f++) {
        const { look, up } = axes[f];
        cam.position.set(0, 0, 0); // points are placed relative to the position (float64 here, as the GPU gets them relative to an origin)
        cam.up.set(up[0], up[1], up[2]);
        cam.lookAt(look[0], look[1], look[2]);
        cam.updateMatrixWorld(true);
        const [cx, cy] = cells[f];
        for (const [k, p] of pts.entries()) {
          v.set(p.x - position[0], p.y - position[1], p.z - position[2]);
          const dist = v.length();
          v.project(cam);
          // Inside the frustum: NDC in [-1, 1]³ (z > 1 or < -1: behind or beyond the clip planes).
          if (v.x < -1 || v.x >= 1 || v.y <= -1 || v.y > 1 || v.z < -1 || v.z > 1) continue;
          const x = ((v.x + 1) / 2) * F, y = ((1 - v.y) / 2) * F;
          gl.plot(cx * F + Math.floor(x), cy * F + Math.floor(y), v.z, p.rgb, k + 1);
          radial.plot(cx * F + Math.floor(x), cy * F + Math.floor(y), dist, p.rgb, k + 1);
        }
      }
      for (let f = 0; f < 6; f++) {
        const [cx, cy] = cells[f];
        const a = compare(r, gl, cx * F, cy * F, (cx + 1) * F, (cy + 1) * F);
        // Up and down may hold too little to judge alone (above the eye: tree crowns; below at eye height:
        // a few m² of ground); the four sides always hold thousands, and the whole cube is judged below.
        if (f < 4 || a.coveredReference > 2_000) {
          expectAgreement(a, `face ${f} at heading ${heading} (WebGL depth)`, false);
          expectAgreement(compare(r, radial, cx * F, cy * F, (cx + 1) * F, (cy + 1) * F), `face ${f} at heading ${heading} (radial depth)`, true);
        }
      }
      expectAgreement(compare(r, gl, 0, 0, 3 * F, 2 * F), `whole cube at heading ${heading} (WebGL depth)`, false);
      expectAgreement(compare(r, radial, 0, 0, 3 * F, 2 * F), `whole cube at heading ${heading} (radial depth)`, true);
    });
  }

  it('the front of an equirect matches the front camera frame turned into azimuth/elevation', async () => {
    const W = 1536, H = 768, heading = 120;
    const position: [number, number, number] = [(meta.min[0] + meta.max[0]) / 2 + 3, (meta.min[1] + meta.max[1]) / 2 - 4, ground + 4];
    const r = await renderer.render(request({ projection: 'equirect', width: W, height: H, heading, position }));
    const pts = drawnPoints(r);
    const { look, up } = cubeFaceAxes(heading)[0];
    const cam = new THREE.PerspectiveCamera(90, 1, 0.01, 10_000);
    cam.up.set(up[0], up[1], up[2]);
    cam.lookAt(look[0], look[1], look[2]);
    cam.updateMatrixWorld(true);
    const view = cam.matrixWorldInverse;
    const ref = new RefImage(W, H);
    const v = new THREE.Vector3();
    const DEG = 180 / Math.PI;
    for (const [k, p] of pts.entries()) {
      v.set(p.x - position[0], p.y - position[1], p.z - position[2]).applyMatrix4(view);
      const az = Math.atan2(v.x, -v.z) * DEG, el = Math.atan2(v.y, Math.hypot(v.x, v.z)) * DEG;
      const x = (az / 360 + 0.5) * W, y = (0.5 - el / 180) * H;
      // A 1 px splat widened to 1/cos(el) columns: the pixels whose centres lie in [x − w/2, x + w/2).
      const w = 1 / Math.cos(el / DEG), depth = v.length();
      for (let i = Math.ceil(x - w / 2 - 0.5); i + 0.5 < x + w / 2; i++) ref.plot(((i % W) + W) % W, Math.floor(y), depth, p.rgb, k + 1);
    }
    const x0 = Math.round(W * (0.5 - 60 / 360)), x1 = Math.round(W * (0.5 + 60 / 360));
    const y0 = Math.round(H * (0.5 - 30 / 180)), y1 = Math.round(H * (0.5 + 30 / 180));
    expectAgreement(compare(r, ref, x0, y0, x1, y1), 'equirect front', true);
  });
});
