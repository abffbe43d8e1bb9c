/**
 * One decoded ODS panorama (both eyes, left on top) and the two ways of showing it: a WebXR equirect layer
 * (`stereo-top-bottom`, the compositor samples it: sharpest, cheapest) or two inverted spheres, each on its
 * eye's camera layer (three.js's XR cameras see layer 1 on the left eye, 2 on the right).
 */
import * as THREE from 'three';

export interface Panorama {
  url: string; width: number; height: number;
  /** The whole image (top: left eye), decoded; what the spheres' texture is made from. */
  bitmap: ImageBitmap;
  /** The encoded image, kept to cut each eye's half for an equirect layer. */
  blob: Blob;
}

/** The API's error message (`{ error: { message } }`) or the status line. */
async function httpError(res: Response, what: string): Promise<Error> {
  let msg = `HTTP ${res.status}`;
  try { const j = await res.json() as { error?: { message?: string } }; if (j?.error?.message) msg = j.error.message; } catch { /* not JSON */ }
  return new Error(`${what}: ${msg}`);
}

/** fetch() (so a share link's header goes along; the 303 to the content-addressed image is followed) + decode. */
export async function loadPanorama(url: string, headers: Record<string, string>, signal?: AbortSignal): Promise<Panorama> {
  const res = await fetch(url, { headers, signal });
  if (!res.ok) throw await httpError(res, 'panorama');
  const blob = await res.blob();
  const bitmap = await createImageBitmap(blob);
  if (bitmap.height % 2) { bitmap.close(); throw new Error(`panorama: ${bitmap.width}×${bitmap.height} is not a top-bottom stereo image (odd height)`); }
  return { url: res.url, width: bitmap.width, height: bitmap.height, bitmap, blob };
}

export async function getJson<T>(url: string, headers: Record<string, string>, what: string): Promise<T> {
  const res = await fetch(url, { headers });
  if (!res.ok) throw await httpError(res, what);
  return res.json() as Promise<T>;
}

/** The panorama sphere's radius (m): far beyond the text panel, well inside the XR camera's far plane. */
const RADIUS = 100;
const SEG_U = 128, SEG_V = 64;

/**
 * An inverted sphere (seen from inside) whose texture coordinates take one eye's half of the ODS image:
 * vertex (i, j) looks at relative azimuth a = (u − 0.5)·360° and elevation el = (0.5 − v)·180° (u = i/SEG_U,
 * v = j/SEG_V), i.e. the image's own equirect rule, so the image centre is straight ahead (−z). Rows are
 * kept half a texel inside the eye's half: bilinear filtering at the nadir row must not blend in the other eye.
 */
function eyeGeometry(eye: 'left' | 'right', imageHeight: number): THREE.BufferGeometry {
  const pos = new Float32Array((SEG_U + 1) * (SEG_V + 1) * 3), uv = new Float32Array((SEG_U + 1) * (SEG_V + 1) * 2);
  const v0 = eye === 'left' ? 0 : 0.5, inset = 0.5 / imageHeight;
  let k = 0;
  for (let j = 0; j <= SEG_V; j++) {
    const v = j / SEG_V, el = (0.5 - v) * Math.PI;
    for (let i = 0; i <= SEG_U; i++, k++) {
      const u = i / SEG_U, a = (u - 0.5) * 2 * Math.PI;
      pos[k * 3] = RADIUS * Math.sin(a) * Math.cos(el);
      pos[k * 3 + 1] = RADIUS * Math.sin(el);
      pos[k * 3 + 2] = -RADIUS * Math.cos(a) * Math.cos(el);
      uv[k * 2] = u;
      // flipY is off (an ImageBitmap is uploaded as it is): t = 0 is the image's first row
      uv[k * 2 + 1] = Math.min(v0 + 0.5 - inset, Math.max(v0 + inset, v0 + v / 2));
    }
  }
  const index: number[] = [];
  for (let j = 0; j < SEG_V; j++) {
    for (let i = 0; i < SEG_U; i++) {
      const a = j * (SEG_U + 1) + i, b = a + SEG_U + 1;
      index.push(a, b, a + 1, b, b + 1, a + 1);
    }
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
  g.setAttribute('uv', new THREE.BufferAttribute(uv, 2));
  g.setIndex(index);
  return g;
}

/** The sphere fallback: two meshes sharing one texture, the left eye's on camera layer 1, the right's on 2. */
export class EyeSpheres {
  readonly group = new THREE.Group();
  private texture: THREE.Texture | null = null;
  private meshes: THREE.Mesh[] = [];
  private imageHeight = 0;

  show(p: Panorama): void {
    const texture = new THREE.Texture(p.bitmap);
    texture.flipY = false;
    // bytes as they come: the page's output colour space is linear too, so a pixel shows the value the server drew
    texture.colorSpace = THREE.NoColorSpace;
    // the headset magnifies (about 6.5 px/° in a 2360-wide image against ~20 px/° on the display): no mipmaps
    texture.generateMipmaps = false;
    texture.minFilter = THREE.LinearFilter;
    texture.magFilter = THREE.LinearFilter;
    texture.wrapS = THREE.RepeatWrapping;
    texture.needsUpdate = true;
    if (p.height !== this.imageHeight || !this.meshes.length) this.rebuild(p.height);
    for (const m of this.meshes) (m.material as THREE.MeshBasicMaterial).map = texture;
    for (const m of this.meshes) (m.material as THREE.MeshBasicMaterial).needsUpdate = true;
    this.texture?.dispose();
    this.texture = texture;
  }

  private rebuild(height: number): void {
    for (const m of this.meshes) { this.group.remove(m); m.geometry.dispose(); (m.material as THREE.Material).dispose(); }
    this.imageHeight = height;
    this.meshes = (['left', 'right'] as const).map((eye, i) => {
      const mesh = new THREE.Mesh(eyeGeometry(eye, height), new THREE.MeshBasicMaterial({ side: THREE.DoubleSide, depthWrite: false, toneMapped: false }));
      mesh.layers.set(i + 1);
      mesh.renderOrder = -1;
      mesh.frustumCulled = false;
      mesh.name = `panorama-${eye}`;
      this.group.add(mesh);
      return mesh;
    });
  }
}

/** Whether this browser can make equirect composition layers (the session must also grant 'layers'). */
export const layersAvailable = (): boolean =>
  typeof XRWebGLBinding !== 'undefined' && 'createEquirectLayer' in XRWebGLBinding.prototype;

/**
 * The layers path: one static `stereo-top-bottom` equirect layer per panorama (a static layer is written once,
 * when the compositor says it needs it; a new panorama gets a new layer, swapped in when it is written, so the
 * old one stays on screen until then). Each eye's half is cut from the encoded image and uploaded into its
 * sub-image's viewport, flipped: an ImageBitmap ignores UNPACK_FLIP_Y, and the layer's texture is bottom-up.
 */
export class EquirectLayerView {
  layer: XREquirectLayer | null = null;
  private pending: { p: Panorama; layer: XREquirectLayer; eyes: Promise<ImageBitmap[]>; ready: ImageBitmap[] | null } | null = null;

  constructor(private binding: XRWebGLBinding, private space: XRReferenceSpace,
              private gl: WebGL2RenderingContext, private onSwap: (layers: XRLayer[]) => void) {}

  show(p: Panorama): void {
    const h = p.height / 2;
    const layer = this.binding.createEquirectLayer({
      space: this.space, viewPixelWidth: p.width, viewPixelHeight: h, layout: 'stereo-top-bottom', isStatic: true,
      // radius 0: at infinity (the panorama has no depth to show); the whole sphere, centred on −z (the heading)
      radius: 0, centralHorizontalAngle: 2 * Math.PI, upperVerticalAngle: Math.PI / 2, lowerVerticalAngle: -Math.PI / 2,
    });
    const eyes = Promise.all([0, h].map((y0) => createImageBitmap(p.blob, 0, y0, p.width, h, { imageOrientation: 'flipY' })));
    this.pending?.layer.destroy();
    const pending = { p, layer, eyes, ready: null as ImageBitmap[] | null };
    this.pending = pending;
    void eyes.then((b) => { pending.ready = b; });
  }

  /** In the XR frame: write a pending layer when its halves are decoded, and the current one when it was lost. */
  frame(frame: XRFrame): boolean {
    let swapped = false;
    if (this.pending?.ready && this.pending.layer.needsRedraw) {
      this.write(this.pending.layer, this.pending.ready, frame);
      for (const b of this.pending.ready) b.close();
      const old = this.layer;
      this.layer = this.pending.layer;
      this.pending = null;
      this.onSwap([this.layer]);
      old?.destroy();
      swapped = true;
    }
    return swapped;
  }

  private write(layer: XREquirectLayer, halves: ImageBitmap[], frame: XRFrame): void {
    const gl = this.gl;
    (['left', 'right'] as const).forEach((eye, i) => {
      const sub = this.binding.getSubImage(layer, frame, eye);
      const vp = sub.viewport;
      gl.bindTexture(gl.TEXTURE_2D, sub.colorTexture);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, vp.x, vp.y, vp.width, vp.height, gl.RGBA, gl.UNSIGNED_BYTE, halves[i]);
    });
    gl.bindTexture(gl.TEXTURE_2D, null);
  }
}
