/**
 * Reading back what each eye was drawn with, for the test hook: a few pixels of each eye's viewport, read
 * right after the frame is rendered (before the browser composites it), with the direction each looks along.
 * A sample costs a synchronous readPixels, so it is only taken on the frame after a request.
 */
import * as THREE from 'three';
import { compassLook } from '../panorama/link.ts';
import { xrToWorld } from './frame.ts';
import type { Vec3 } from '../api.ts';

/** Normalised device coordinates sampled in each eye (a 5 × 5 grid over the middle of the view). */
const NDC = [-0.5, -0.25, 0, 0.25, 0.5];

export interface EyeSamples {
  left: [number, number, number][]; right: [number, number, number][];
  /** For each sample: the compass azimuth and elevation (degrees, world frame) its pixel looks along. */
  leftDirs: [number, number][]; rightDirs: [number, number][];
  /** The panorama on screen when the samples were read. */
  panorama: string | null;
}

export function readEyeSamples(gl: WebGL2RenderingContext, framebuffer: WebGLFramebuffer | null, cameras: THREE.PerspectiveCamera[], heading: number, panorama: string | null): EyeSamples | null {
  if (cameras.length < 2) return null;
  const prev = gl.getParameter(gl.READ_FRAMEBUFFER_BINDING) as WebGLFramebuffer | null;
  gl.bindFramebuffer(gl.READ_FRAMEBUFFER, framebuffer);
  const px = new Uint8Array(4);
  const out: EyeSamples = { left: [], right: [], leftDirs: [], rightDirs: [], panorama };
  const v = new THREE.Vector3(), o = new THREE.Vector3();
  cameras.slice(0, 2).forEach((cam, i) => {
    const vp = (cam as THREE.PerspectiveCamera & { viewport: THREE.Vector4 }).viewport;
    o.setFromMatrixPosition(cam.matrixWorld);
    for (const ny of NDC) {
      for (const nx of NDC) {
        // GL window coordinates: origin bottom-left, like NDC's y
        const x = Math.floor(vp.x + (nx + 1) / 2 * vp.z), y = Math.floor(vp.y + (ny + 1) / 2 * vp.w);
        gl.readPixels(x, y, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
        // the centre of that pixel, back through the eye's projection
        const cx = ((x + 0.5 - vp.x) / vp.z) * 2 - 1, cy = ((y + 0.5 - vp.y) / vp.w) * 2 - 1;
        v.set(cx, cy, 0.5).applyMatrix4(cam.projectionMatrixInverse).applyMatrix4(cam.matrixWorld).sub(o).normalize();
        const { heading: az, pitch: el } = compassLook(xrToWorld([v.x, v.y, v.z] as Vec3, heading));
        (i === 0 ? out.left : out.right).push([px[0], px[1], px[2]]);
        (i === 0 ? out.leftDirs : out.rightDirs).push([az, el]);
      }
    }
  });
  gl.bindFramebuffer(gl.READ_FRAMEBUFFER, prev);
  return out;
}
