/**
 * Shows an equirect panorama on a WebGL2 canvas: one full-screen triangle whose fragment shader turns its
 * pixel into a world direction (camera.ts's pinhole) and that direction into the panorama's texel by the
 * equirect rule of @vantage/panorama/projection (x = (a/360 + 0.5)·W, y = (0.5 − el/180)·H, a the azimuth
 * relative to the panorama's heading). The same as an inverted textured sphere, without three.js (the page's
 * script stays a few tens of kB) and without the sphere's facets near the poles.
 *
 * A new image is uploaded into a second texture and swapped in whole: the old one stays on screen until then.
 */
import { basis, focalPx, type Look } from './camera.ts';

const VS = `#version 300 es
void main() {
  // one triangle covering the viewport
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}`;

const FS = `#version 300 es
precision highp float;
uniform sampler2D uTex;
uniform vec3 uF, uR, uU;
uniform vec2 uCentre;
uniform float uFocal, uHeading;
out vec4 outColor;
const float PI = 3.14159265358979;
void main() {
  vec2 q = (gl_FragCoord.xy - uCentre) / uFocal;
  vec3 d = normalize(uF + uR * q.x + uU * q.y);
  float az = atan(d.x, d.y);                 // compass azimuth: clockwise from +y
  float el = asin(clamp(d.z, -1.0, 1.0));
  vec2 uv = vec2(fract((az - uHeading) / (2.0 * PI) + 0.5), 0.5 - el / PI);
  // Mip level from the derivatives of a copy that does not jump at the seam behind the panorama's heading.
  vec2 uv2 = vec2(fract(uv.x + 0.5) - 0.5, uv.y);
  vec2 dx = dFdx(uv), dx2 = dFdx(uv2), dy = dFdy(uv), dy2 = dFdy(uv2);
  dx.x = abs(dx.x) < abs(dx2.x) ? dx.x : dx2.x;
  dy.x = abs(dy.x) < abs(dy2.x) ? dy.x : dy2.x;
  outColor = vec4(textureGrad(uTex, uv, dx, dy).rgb, 1.0);
}`;

function shader(gl: WebGL2RenderingContext, type: number, src: string): WebGLShader {
  const s = gl.createShader(type)!;
  gl.shaderSource(s, src);
  gl.compileShader(s);
  if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(`panorama shader: ${gl.getShaderInfoLog(s)}`);
  return s;
}

export class PanoramaDisplay {
  readonly gl: WebGL2RenderingContext;
  readonly maxTexture: number;
  private readonly prog: WebGLProgram;
  private readonly loc: Record<'tex' | 'f' | 'r' | 'u' | 'centre' | 'focal' | 'heading', WebGLUniformLocation | null>;
  private tex: WebGLTexture | null = null;
  /** Heading (degrees) of the panorama on screen: the direction its image centre looks along. */
  private heading = 0;
  private frame = 0;
  /** Called after each frame drawn (labels follow the view). */
  onFrame: () => void = () => {};

  constructor(readonly canvas: HTMLCanvasElement, private readonly look: () => Look) {
    const gl = canvas.getContext('webgl2', { antialias: false, depth: false, alpha: false, preserveDrawingBuffer: false });
    if (!gl) throw new Error('This browser has no WebGL2: the panorama cannot be shown');
    this.gl = gl;
    this.maxTexture = gl.getParameter(gl.MAX_TEXTURE_SIZE) as number;
    const p = gl.createProgram()!;
    gl.attachShader(p, shader(gl, gl.VERTEX_SHADER, VS));
    gl.attachShader(p, shader(gl, gl.FRAGMENT_SHADER, FS));
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(`panorama program: ${gl.getProgramInfoLog(p)}`);
    this.prog = p;
    const u = (n: string) => gl.getUniformLocation(p, n);
    this.loc = { tex: u('uTex'), f: u('uF'), r: u('uR'), u: u('uU'), centre: u('uCentre'), focal: u('uFocal'), heading: u('uHeading') };
    gl.bindVertexArray(gl.createVertexArray());
    // Phones drop the GL context of a page left in the background: the page comes back from its link (the
    // hash holds the view), which makes the program, the texture and the image again.
    canvas.addEventListener('webglcontextlost', (e) => e.preventDefault());
    canvas.addEventListener('webglcontextrestored', () => location.reload());
    new ResizeObserver(() => this.resize()).observe(canvas);
    this.resize();
  }

  get hasImage(): boolean { return this.tex !== null; }

  private resize(): void {
    const dpr = window.devicePixelRatio || 1;
    const w = Math.max(1, Math.round(this.canvas.clientWidth * dpr)), h = Math.max(1, Math.round(this.canvas.clientHeight * dpr));
    if (this.canvas.width !== w || this.canvas.height !== h) { this.canvas.width = w; this.canvas.height = h; }
    this.draw();
  }

  /** Puts a decoded panorama on screen (the previous one stays until this is uploaded), then draws. */
  show(image: ImageBitmap, heading: number): void {
    const gl = this.gl;
    const t = gl.createTexture()!;
    gl.bindTexture(gl.TEXTURE_2D, t);
    gl.pixelStorei(gl.UNPACK_FLIP_Y_WEBGL, false);
    gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA8, gl.RGBA, gl.UNSIGNED_BYTE, image);
    gl.generateMipmap(gl.TEXTURE_2D);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.REPEAT);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR_MIPMAP_LINEAR);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, gl.LINEAR);
    if (this.tex) gl.deleteTexture(this.tex);
    this.tex = t;
    this.heading = heading;
    this.drawNow();
  }

  /** Draws at the next animation frame (once, however often it is asked). */
  draw(): void {
    if (this.frame) return;
    this.frame = requestAnimationFrame(() => { this.frame = 0; this.drawNow(); });
  }

  private drawNow(): void {
    const gl = this.gl;
    gl.viewport(0, 0, this.canvas.width, this.canvas.height);
    gl.clearColor(0.086, 0.094, 0.114, 1);
    gl.clear(gl.COLOR_BUFFER_BIT);
    if (this.tex) {
      const l = this.look();
      const { f, r, u } = basis(l);
      gl.useProgram(this.prog);
      gl.activeTexture(gl.TEXTURE0);
      gl.bindTexture(gl.TEXTURE_2D, this.tex);
      gl.uniform1i(this.loc.tex, 0);
      gl.uniform3fv(this.loc.f, f); gl.uniform3fv(this.loc.r, r); gl.uniform3fv(this.loc.u, u);
      gl.uniform2f(this.loc.centre, this.canvas.width / 2, this.canvas.height / 2);
      gl.uniform1f(this.loc.focal, focalPx(l, this.canvas.height));
      gl.uniform1f(this.loc.heading, (this.heading * Math.PI) / 180);
      gl.drawArrays(gl.TRIANGLES, 0, 3);
    }
    this.onFrame();
  }
}
