/**
 * Screen-space ambient occlusion from the points' depth alone (points have no normals): per pixel, samples
 * on a disc of `radius` metres (projected at the pixel's depth) darken it by how many lie in front of it by up
 * to a few radii — creases, walls' feet and the ground under trees darken, open surfaces stay lit. A
 * full-screen pass over the colour and depth targets of the point pass (EDL's, shared); with EDL on it runs on
 * EDL's shaded image, so the two combine. The sample pattern is a fixed per-pixel rotation (no temporal
 * noise), so a settled view renders the same image and needs no further frames.
 */
import * as THREE from 'three';

const SAMPLES = 16;

export class AmbientOcclusion {
  /** EDL's shaded image when both effects are on (SSAO reads it as its colour input). */
  readonly intermediate = new THREE.WebGLRenderTarget(1, 1, { depthBuffer: false, minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter });
  readonly material: THREE.ShaderMaterial;
  private scene = new THREE.Scene();
  private cam = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);

  constructor() {
    this.material = new THREE.ShaderMaterial({
      glslVersion: THREE.GLSL3, depthTest: false, depthWrite: false,
      uniforms: {
        tColor: { value: null }, tDepth: { value: null }, uTexel: { value: new THREE.Vector2(1, 1) },
        uStrength: { value: 1 }, uRadius: { value: 1.5 }, uNear: { value: 0.1 }, uFar: { value: 1000 }, uProj: { value: 1000 },
        uBg: { value: new THREE.Color() },
      },
      vertexShader: /* glsl */ `out vec2 vUv; void main() { vUv = uv; gl_Position = vec4(position.xy, 0.0, 1.0); }`,
      fragmentShader: /* glsl */ `
        precision highp float;
        in vec2 vUv;
        uniform sampler2D tColor; uniform sampler2D tDepth;
        uniform vec2 uTexel; uniform float uStrength; uniform float uRadius; uniform float uNear; uniform float uFar; uniform float uProj;
        uniform vec3 uBg;
        out vec4 outColor;
        // Eye distance of the point drawn at uv; -1 where nothing is drawn.
        float eyeZ(vec2 uv) {
          float d = texture(tDepth, uv).x;
          if (d >= 1.0) return -1.0;
          return uNear * uFar / (uFar - d * (uFar - uNear));
        }
        void main() {
          float z = eyeZ(vUv);
          if (z < 0.0) { outColor = vec4(uBg, 1.0); return; }
          // the radius in pixels at this depth (uProj: pixels per metre at 1 m), kept to a sane window
          float rpx = clamp(uRadius * uProj / z, 2.0, 48.0);
          float spin = fract(sin(dot(floor(gl_FragCoord.xy), vec2(12.9898, 78.233))) * 43758.5453) * 6.2831853;
          float occ = 0.0, n = 0.0;
          for (int i = 0; i < ${SAMPLES}; i++) {
            float f = (float(i) + 0.5) / ${SAMPLES}.0;
            float a = spin + float(i) * 2.3999632; // golden angle
            vec2 uv = vUv + vec2(cos(a), sin(a)) * sqrt(f) * rpx * uTexel;
            float s = eyeZ(uv);
            if (s < 0.0) continue;
            n += 1.0;
            float dz = z - s; // > 0: the sample is in front of this point
            occ += smoothstep(0.02 * uRadius, uRadius, dz) * (1.0 - smoothstep(2.0 * uRadius, 4.0 * uRadius, dz));
          }
          float ao = n > 0.0 ? 1.0 - uStrength * occ / n : 1.0;
          outColor = vec4(texture(tColor, vUv).rgb * clamp(ao, 0.0, 1.0), 1.0);
        }`,
    });
    const quad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), this.material);
    quad.frustumCulled = false;
    this.scene.add(quad);
  }

  setSize(w: number, h: number): void {
    this.intermediate.setSize(w, h);
    this.material.uniforms.uTexel.value.set(1 / w, 1 / h);
  }

  /** Shade `color` by the occlusion of `depth` onto the canvas; `pixelsPerUnit`: buffer height / (2 tan(fov/2)). */
  render(renderer: THREE.WebGLRenderer, camera: THREE.PerspectiveCamera, color: THREE.Texture, depth: THREE.Texture, pixelsPerUnit: number, bg: THREE.Color): void {
    const u = this.material.uniforms;
    u.tColor.value = color; u.tDepth.value = depth;
    u.uNear.value = camera.near; u.uFar.value = camera.far; u.uProj.value = pixelsPerUnit; u.uBg.value.copy(bg);
    renderer.setRenderTarget(null);
    renderer.render(this.scene, this.cam);
  }
}
