/**
 * The text panel of the scene: a plane with a canvas texture (the headset shows no DOM), seen by both eyes
 * (camera layer 0), placed in front of the user along the direction that was picked.
 */
import * as THREE from 'three';
import { pickRows, type PickedPoint } from '../panorama/requests.ts';

const W = 768, H = 384, LINE = 40;

export class TextPanel {
  readonly mesh: THREE.Mesh;
  private canvas = document.createElement('canvas');
  private ctx: CanvasRenderingContext2D;
  private texture: THREE.CanvasTexture;
  lines: string[] = [];

  constructor() {
    this.canvas.width = W; this.canvas.height = H;
    this.ctx = this.canvas.getContext('2d')!;
    this.texture = new THREE.CanvasTexture(this.canvas);
    this.texture.colorSpace = THREE.NoColorSpace;
    this.mesh = new THREE.Mesh(new THREE.PlaneGeometry(0.64, 0.32), new THREE.MeshBasicMaterial({ map: this.texture, transparent: true, toneMapped: false }));
    this.mesh.visible = false;
    this.mesh.name = 'pick-panel';
  }

  /** Text drawn as text (fillText): attribute names and values from the server are never markup here. */
  show(lines: string[]): void {
    this.lines = lines;
    const c = this.ctx;
    c.clearRect(0, 0, W, H);
    c.fillStyle = 'rgba(18, 20, 26, 0.88)';
    c.fillRect(0, 0, W, H);
    c.fillStyle = '#f2f2f2';
    c.font = '30px system-ui, sans-serif';
    c.textBaseline = 'top';
    lines.slice(0, Math.floor((H - 16) / LINE)).forEach((l, i) => c.fillText(l, 20, 14 + i * LINE, W - 40));
    this.texture.needsUpdate = true;
    this.mesh.visible = true;
  }

  /** In front of `eye` along `dir` (XR space, unit), 1.2 m away and a little below, turned to face the eye. */
  place(eye: THREE.Vector3, dir: THREE.Vector3): void {
    const flat = new THREE.Vector3(dir.x, 0, dir.z);
    if (flat.lengthSq() < 1e-6) flat.set(0, 0, -1);
    flat.normalize();
    this.mesh.position.copy(eye).addScaledVector(flat, 1.2);
    this.mesh.position.y -= 0.25;
    this.mesh.lookAt(eye);
  }

  hide(): void { this.mesh.visible = false; }
}

/** The lines a pick answer shows: the dataset, then the phone viewer's rows (position, distance, attributes). */
export function pickLines(point: PickedPoint | null): string[] {
  if (!point) return ['No point there'];
  const [[, dataset], ...rest] = pickRows(point);
  return [dataset, ...rest.map(([k, v]) => `${k}: ${v}`)];
}
