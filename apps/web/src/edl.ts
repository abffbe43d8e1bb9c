/** Eye-Dome Lighting: points go to an offscreen target with a depth texture; a full-screen pass shades by log-depth differences. */
import * as THREE from 'three';

export class EyeDomeLighting {
  readonly target: THREE.WebGLRenderTarget;
  private quad: THREE.Mesh;
  private scene = new THREE.Scene();
  private cam = new THREE.OrthographicCamera(-1, 1, 1, -1, 0, 1);
  readonly material: THREE.ShaderMaterial;

  constructor() {
    this.target = new THREE.WebGLRenderTarget(1, 1, { depthBuffer: true, minFilter: THREE.NearestFilter, magFilter: THREE.NearestFilter });
    this.target.depthTexture = new THREE.DepthTexture(1, 1, THREE.UnsignedIntType);
    this.material = new THREE.ShaderMaterial({
      glslVersion: THREE.GLSL3,
      depthTest: false, depthWrite: false,
      uniforms: {
        tColor: { value: this.target.texture }, tDepth: { value: this.target.depthTexture },
        uTexel: { value: new THREE.Vector2(1, 1) }, uStrength: { value: 1 }, uRadius: { value: 1.4 },
        uNear: { value: 0.1 }, uFar: { value: 1000 }, uBg: { value: new THREE.Color() },
      },
      vertexShader: /* glsl */ `out vec2 vUv; void main() { vUv = uv; gl_Position = vec4(position.xy, 0.0, 1.0); }`,
      fragmentShader: /* glsl */ `
        precision highp float;
        in vec2 vUv;
        uniform sampler2D tColor; uniform sampler2D tDepth;
        out vec4 outColor;
uniform vec2 uTexel; uniform float uStrength; uniform float uRadius; uniform float uNear; uniform float uFar; uniform vec3 uBg;
        float logDepth(vec2 uv) {
          float d = texture(tDepth, uv).x;
          if (d >= 1.0) return 0.0;
          float z = uNear * uFar / (uFar - d * (uFar - uNear));
          return max(log2(z), 1e-4);
        }
        void main() {
          float c = logDepth(vUv);
          float sum = 0.0;
          for (int i = 0; i < 8; i++) {
            float a = float(i) * 0.785398;
            float n = logDepth(vUv + vec2(cos(a), sin(a)) * uRadius * uTexel);
            if (n != 0.0) sum += (c == 0.0) ? 100.0 : max(0.0, c - n);
          }
          float shade = exp(-(sum / 8.0) * 300.0 * uStrength);
          vec3 col = c == 0.0 ? uBg : texture(tColor, vUv).rgb;
          outColor = vec4(col * shade, 1.0);
        }`,
    });
    this.quad = new THREE.Mesh(new THREE.PlaneGeometry(2, 2), this.material);
    this.quad.frustumCulled = false;
    this.scene.add(this.quad);
  }

  setSize(w: number, h: number): void {
    this.target.setSize(w, h);
    this.material.uniforms.uTexel.value.set(1 / w, 1 / h);
  }

  render(renderer: THREE.WebGLRenderer, scene: THREE.Scene, camera: THREE.PerspectiveCamera, bg: THREE.Color): void {
    this.renderScene(renderer, scene, camera, bg);
    this.composite(renderer, camera, bg, null);
  }

  /** The points into the offscreen colour + depth target (which SSAO reads too). */
  renderScene(renderer: THREE.WebGLRenderer, scene: THREE.Scene, camera: THREE.PerspectiveCamera, bg: THREE.Color): void {
    renderer.setRenderTarget(this.target);
    renderer.setClearColor(bg, 1);
    renderer.clear();
    renderer.render(scene, camera);
  }

  /** The shaded image of the target into `out` (null: the canvas). */
  composite(renderer: THREE.WebGLRenderer, camera: THREE.PerspectiveCamera, bg: THREE.Color, out: THREE.WebGLRenderTarget | null): void {
    const u = this.material.uniforms;
    u.uNear.value = camera.near; u.uFar.value = camera.far; u.uBg.value.copy(bg);
    renderer.setRenderTarget(out);
    renderer.render(this.scene, this.cam);
  }
}
