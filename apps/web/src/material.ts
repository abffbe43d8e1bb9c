/** The point ShaderMaterial: every style is a uniform switch over attributes already on the GPU. */
import * as THREE from 'three';
import { classTable, rampTable, type RampName } from '@vantage/styles';

// The style names, ramps and class palette have one home, shared with the server's panorama renderer.
export { ASPRS, RAMPS, SIZE_MODES, STYLES, rampColor, type RampName, type SizeMode, type StyleName } from '@vantage/styles';

function rampTexture(name: RampName): THREE.DataTexture {
  const data = rampTable(name);
  const tex = new THREE.DataTexture(data, 256, 1, THREE.RGBAFormat);
  tex.magFilter = THREE.LinearFilter; tex.minFilter = THREE.LinearFilter; tex.needsUpdate = true;
  return tex;
}

const vertexShader = /* glsl */ `
precision highp float;
in vec3 rgb;
in float intensity;
in float classification;
in float returnNumber;
in float numberOfReturns;
in float value;
in float mask;
uniform int uStyle;
uniform int uMask;
uniform int uClassFromValue;
uniform int uSizeMode;
uniform float uSize;
uniform float uProj;
uniform float uAttScale;
uniform float uOctSpacing[8];
uniform float uOriginZ;
uniform vec2 uElevRange;
uniform vec2 uIntensityRange;
uniform vec2 uValueRange;
uniform int uClip;
uniform sampler2D uRamp;
uniform sampler2D uClasses;
out vec3 vColor;
#ifdef PICK
flat out uint vIndex;
#endif

vec3 ramp(float v, vec2 range) {
  // A collapsed range (e.g. [1, 1] to pick a flag) paints its value with the top of the ramp.
  float w = range.y - range.x;
  float t = w > 0.0 ? clamp((v - range.x) / w, 0.0, 1.0) : (v >= range.x ? 1.0 : 0.0);
  return texture(uRamp, vec2(t * 0.996 + 0.002, 0.5)).rgb;
}

void main() {
  vec4 mv = modelViewMatrix * vec4(position, 1.0);
  // The class: the dataset's own, or (classification style over a layer, e.g. classes.classification) the value.
  bool noClass = uClassFromValue == 1 && value < -1.0e37;
  float klass = uClassFromValue == 1 ? value : classification;
  vec4 cls = noClass ? vec4(0.45, 0.45, 0.45, 1.0) : texture(uClasses, vec2((klass + 0.5) / 256.0, 0.5));
  // Hidden: a class switched off, (attribute style, "only in range") a value outside the range or none, or
  // (a mask, e.g. "significant only") a mask value other than 1.
  bool outside = uClip == 1 && (value < -1.0e37 || value < uValueRange.x || value > uValueRange.y);
  bool masked = uMask == 1 && !(mask > 0.5 && mask < 1.5);
  if (cls.a < 0.5 || outside || masked) { gl_Position = vec4(2.0, 2.0, 2.0, 1.0); gl_PointSize = 0.0; return; }
  gl_Position = projectionMatrix * mv;
#ifdef PICK
  vIndex = uint(gl_VertexID); // the point's index in the node: draws are non-indexed, from vertex 0
#endif
  float px;
  if (uSizeMode == 0) px = uSize * 2.0;
  else if (uSizeMode == 1) px = uSize * uAttScale * uProj / max(-mv.z, 1e-3);
  else {
    int oct = (position.x > 0.0 ? 4 : 0) + (position.y > 0.0 ? 2 : 0) + (position.z > 0.0 ? 1 : 0);
    px = uSize * uOctSpacing[oct] * uProj / max(-mv.z, 1e-3);
  }
  gl_PointSize = clamp(px, 1.0, 48.0);
  if (uStyle == 0) vColor = rgb;
  else if (uStyle == 1) vColor = ramp((modelMatrix * vec4(position, 1.0)).z + uOriginZ, uElevRange);
  else if (uStyle == 2) { float t = clamp((intensity - uIntensityRange.x) / max(uIntensityRange.y - uIntensityRange.x, 1e-9), 0.0, 1.0); vColor = vec3(t); }
  else if (uStyle == 3) vColor = cls.rgb;
  else if (uStyle == 4) { // @vantage/styles RETURN_COLORS, as floats
    if (numberOfReturns <= 1.0) vColor = vec3(1.0, 0.85, 0.1);
    else if (returnNumber <= 1.0) vColor = vec3(0.9, 0.15, 0.1);
    else if (returnNumber >= numberOfReturns) vColor = vec3(0.15, 0.35, 1.0);
    else vColor = vec3(0.1, 0.8, 0.3);
  }
  else if (value < -1.0e37) vColor = vec3(0.45); // no layer value (NO_DATA_VALUE in core/values.ts)
  else vColor = ramp(value, uValueRange);
}
`;

const fragmentShader = /* glsl */ `
precision highp float;
in vec3 vColor;
out vec4 outColor;
uniform int uRound;
void main() {
  if (uRound == 1) { vec2 c = gl_PointCoord - 0.5; if (dot(c, c) > 0.25) discard; }
  outColor = vec4(vColor, 1.0);
}
`;

/** The id pass (core/pick.ts): the drawn node's slot + 1, the point's index and its depth, as integers. */
const pickFragmentShader = /* glsl */ `
precision highp float;
precision highp int;
flat in uint vIndex;
uniform int uRound;
uniform uint uSlot;
layout(location = 0) out uvec4 outId;
void main() {
  if (uRound == 1) { vec2 c = gl_PointCoord - 0.5; if (dot(c, c) > 0.25) discard; }
  outId = uvec4(uSlot + 1u, vIndex, floatBitsToUint(gl_FragCoord.z), 0u);
}
`;

export class PointMaterial extends THREE.ShaderMaterial {
  private ramps = new Map<RampName, THREE.DataTexture>();
  readonly classData = new Uint8Array(256 * 4);
  readonly classTex: THREE.DataTexture;

  constructor() {
    const classTex = new THREE.DataTexture(new Uint8Array(256 * 4), 256, 1, THREE.RGBAFormat);
    super({
      glslVersion: THREE.GLSL3,
      vertexShader, fragmentShader,
      uniforms: {
        uStyle: { value: 0 }, uSizeMode: { value: 2 }, uSize: { value: 1 }, uProj: { value: 1000 }, uAttScale: { value: 0.1 },
        uOctSpacing: { value: new Array(8).fill(1) }, uOriginZ: { value: 0 },
        uElevRange: { value: new THREE.Vector2(0, 1) }, uIntensityRange: { value: new THREE.Vector2(0, 65535) },
        uValueRange: { value: new THREE.Vector2(0, 1) }, uRamp: { value: null }, uClasses: { value: classTex }, uRound: { value: 1 },
        uClip: { value: 0 }, uMask: { value: 0 }, uClassFromValue: { value: 0 },
      },
    });
    this.classTex = classTex;
    (classTex.image.data as Uint8Array).set(this.classData);
    this.setHiddenClasses([]);
    this.setRamp('viridis');
  }

  private pick?: THREE.ShaderMaterial;

  /**
   * The id-pass twin of this material: the same vertex shader and the same uniform objects (size, shape,
   * hidden classes, mask, range clip), so that exactly what is seen can be picked, at the same size.
   */
  get pickMaterial(): THREE.ShaderMaterial {
    if (!this.pick) {
      this.uniforms.uSlot = { value: 0 };
      this.pick = new THREE.ShaderMaterial({
        glslVersion: THREE.GLSL3, vertexShader, fragmentShader: pickFragmentShader, uniforms: this.uniforms,
        defines: { PICK: '' }, blending: THREE.NoBlending,
      });
    }
    return this.pick;
  }

  setRamp(name: RampName): void {
    let t = this.ramps.get(name);
    if (!t) { t = rampTexture(name); this.ramps.set(name, t); }
    this.uniforms.uRamp.value = t;
  }

  setHiddenClasses(hidden: number[]): void {
    (this.classTex.image.data as Uint8Array).set(classTable(hidden));
    this.classTex.needsUpdate = true;
  }
}
