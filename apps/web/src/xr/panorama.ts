/**
 * One decoded ODS panorama (both eyes, left on top) and the two ways of showing it: a WebXR equirect layer
 * (`stereo-top-bottom`, the compositor samples it: sharpest, cheapest) or two inverted spheres, each on its
 * eye's camera layer (three.js's XR cameras see layer 1 on the left eye, 2 on the right).
 */
import * as THREE from 'three';
import { fetchPanorama } from '../panorama/requests.ts';

export interface Panorama {
  url: string; width: number; height: number;
  /** The whole image (top: left eye), decoded; what the spheres' texture is made from. */
  bitmap: ImageBitmap;
  /** The encoded image, kept to cut each eye's half for an equirect layer. */
  blob: Blob;
}

/** An ODS panorama, fetched and decoded (../panorama/requests.ts), checked to hold two eyes. */
export async function loadPanorama(url: string, signal?: AbortSignal): Promise<Panorama> {
  const { image: bitmap, blob, url: at } = await fetchPanorama(url, signal);
  if (bitmap.height % 2) { bitmap.close(); throw new Error(`Panorama: ${bitmap.width}×${bitmap.height} is not a top-bottom stereo image (odd height)`); }
  return { url: at, width: bitmap.width, height: bitmap.height, bitmap, blob };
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
 * old one stays on screen until then). The image is decoded flipped (an ImageBitmap ignores UNPACK_FLIP_Y and a
 * layer's texture is bottom-up), so the left eye, on top in the image, lands in the texture's upper half.
 */
export class EquirectLayerView {
  layer: XREquirectLayer | null = null;
  /** The URL of the panorama the current layer holds. */
  shown: string | null = null;
  /** The current layer's image (flipped), kept to write it again. */
  private image: ImageBitmap | null = null;
  private pending: { p: Panorama; layer: XREquirectLayer | null; ready: ImageBitmap | null } | null = null;

  constructor(private binding: XRWebGLBinding, private space: XRReferenceSpace,
              private gl: WebGL2RenderingContext, private onSwap: (layers: XRLayer[]) => void) {}

  show(p: Panorama): void {
    const flipped = createImageBitmap(p.blob, { imageOrientation: 'flipY' });
    this.pending?.layer?.destroy();
    this.pending?.ready?.close();
    const pending = { p, layer: null as XREquirectLayer | null, ready: null as ImageBitmap | null };
    this.pending = pending;
    void flipped.then((b) => { if (this.pending === pending) pending.ready = b; else b.close(); });
  }

  /**
   * The layer is made in a frame, around where the head is then: radius 0 puts the image at infinity, where
   * that position does not matter, but a compositor that cannot draw infinity (iwer's polyfill draws a 25 m
   * sphere about the layer's origin) would otherwise show it 1.6 m low, from the floor.
   */
  private makeLayer(p: Panorama, frame: XRFrame): XREquirectLayer {
    const head = frame.getViewerPose(this.space)?.transform.position ?? { x: 0, y: 0, z: 0 };
    return this.binding.createEquirectLayer({
      space: this.space, viewPixelWidth: p.width, viewPixelHeight: p.height / 2, layout: 'stereo-top-bottom', isStatic: true,
      transform: new XRRigidTransform({ x: head.x, y: head.y, z: head.z }),
      // the whole sphere at infinity, centred on −z (the heading)
      radius: 0, centralHorizontalAngle: 2 * Math.PI, upperVerticalAngle: Math.PI / 2, lowerVerticalAngle: -Math.PI / 2,
    });
  }

  /** In the XR frame: write a pending layer once its image is decoded, and the current one again when the compositor lost it. */
  frame(frame: XRFrame): boolean {
    const pending = this.pending;
    if (pending?.ready && !pending.layer) pending.layer = this.makeLayer(pending.p, frame);
    // `!== false`: a new layer needs its content (iwer's polyfill leaves needsRedraw unset until its first composite)
    if (pending?.ready && pending.layer && pending.layer.needsRedraw !== false) {
      this.write(pending.layer, pending.ready, frame);
      const old = this.layer;
      this.image?.close();
      this.layer = pending.layer;
      this.image = pending.ready;
      this.shown = pending.p.url;
      this.pending = null;
      this.onSwap([this.layer]);
      old?.destroy();
      return true;
    }
    if (this.layer && this.image && this.layer.needsRedraw === true) this.write(this.layer, this.image, frame);
    return false;
  }

  /**
   * Both eyes in one texture (what stereo-top-bottom is): the whole image at once. An eye per texture: each
   * eye's rows of the flipped image (WebGL 2 applies UNPACK_SKIP_ROWS to image sources) into its viewport.
   * (iwer's layers polyfill gives both eyes of a top-bottom layer the lower viewport, so trusting per-eye
   * viewports of a shared texture would write the right eye over the left.)
   */
  private write(layer: XREquirectLayer, image: ImageBitmap, frame: XRFrame): void {
    const gl = this.gl, h = image.height / 2;
    const l = this.binding.getSubImage(layer, frame, 'left'), r = this.binding.getSubImage(layer, frame, 'right');
    if (l.colorTexture === r.colorTexture) {
      gl.bindTexture(gl.TEXTURE_2D, l.colorTexture);
      gl.texSubImage2D(gl.TEXTURE_2D, 0, 0, 0, image.width, image.height, gl.RGBA, gl.UNSIGNED_BYTE, image);
      gl.generateMipmap(gl.TEXTURE_2D);
    } else {
      for (const [sub, skip] of [[l, h], [r, 0]] as const) {
        const vp = sub.viewport;
        gl.bindTexture(gl.TEXTURE_2D, sub.colorTexture);
        gl.pixelStorei(gl.UNPACK_SKIP_ROWS, skip);
        gl.texSubImage2D(gl.TEXTURE_2D, 0, vp.x, vp.y, image.width, h, gl.RGBA, gl.UNSIGNED_BYTE, image);
        gl.generateMipmap(gl.TEXTURE_2D);
      }
      gl.pixelStorei(gl.UNPACK_SKIP_ROWS, 0);
    }
    gl.bindTexture(gl.TEXTURE_2D, null);
  }
}
