/**
 * The workspace's annotations and measurements on the globe as Cesium entities: a point and a label for
 * points, a line for distances, heights, angles and profiles, a polygon for areas, volumes and annotated
 * regions. The list is the three.js view's (the AnnotationLayer: the workspace's elements, followed live);
 * vertices are carried into the workspace frame as the tools draw them (tools/frame.ts), then onto the globe
 * (frame.ts). Labels are drawn text (Cesium's canvas labels), never HTML.
 */
import {
  ArcType, Cartesian2, Color, PolygonHierarchy, ConstantPositionProperty, Entity, HeightReference, LabelStyle, VerticalOrigin, type EntityCollection,
} from 'cesium';
import type { Vec3, WorkspaceElement } from '../api.ts';
import { labelOf, type AnnotationLayer } from '../annotations.ts';
import { storedVertices } from '../tools/frame.ts';
import { SPECS } from '../tools/index.ts';
import type { GlobeFrame } from './frame.ts';

const SPEC_MAP = new Map(SPECS.map((s) => [s.id, s]));
const ANNOTATION = Color.fromCssColorString('#ffd24a'), MEASUREMENT = Color.fromCssColorString('#4ad8ff');

/** What an element is drawn as: `line`, `polygon` or a lone `point`, through its vertices (workspace frame). */
export function elementShape(e: WorkspaceElement, toFrame: (dataset: string, p: Vec3) => Vec3): { kind: 'point' | 'line' | 'polygon'; vertices: Vec3[] } | null {
  if (e.kind !== 'annotation' && e.kind !== 'measurement') return null;
  let pts: Vec3[];
  try { pts = storedVertices(e, SPEC_MAP); } catch { return null; } // a malformed element is left out, not the list
  const d = e.data as { type?: string; dataset?: string; target?: { type?: string } };
  if (e.kind === 'measurement' && typeof d.dataset === 'string') pts = pts.map((p) => toFrame(d.dataset!, p));
  pts = (pts ?? []).filter((p) => Array.isArray(p) && p.length === 3 && p.every(Number.isFinite));
  if (!pts.length) return null;
  const polygon = e.kind === 'annotation' ? d.target?.type !== 'point' : d.type === 'area' || d.type === 'volume';
  if (polygon && pts.length >= 3) return { kind: 'polygon', vertices: pts };
  return { kind: pts.length === 1 ? 'point' : 'line', vertices: pts };
}

export class GlobeElements {
  private readonly entities: Entity[] = [];
  private readonly off: () => void;

  constructor(private readonly collection: EntityCollection, private readonly frame: GlobeFrame, private readonly layer: AnnotationLayer,
    private readonly toFrame: (dataset: string, p: Vec3) => Vec3) {
    this.off = layer.onElements(() => this.draw());
    this.draw();
  }

  /** How many elements are drawn (for the test hook). */
  get count(): number { return this.entities.length; }

  private draw(): void {
    for (const e of this.entities) this.collection.remove(e);
    this.entities.length = 0;
    for (const el of this.layer.elements) {
      const shape = elementShape(el, this.toFrame);
      if (!shape) continue;
      const color = el.kind === 'annotation' ? ANNOTATION : MEASUREMENT;
      const pos = shape.vertices.map((p) => this.frame.toEcef(p));
      const l = labelOf(el);
      const at = l && Array.isArray(l.at) && l.at.length === 3
        ? this.frame.toEcef(l.dataset ? this.toFrame(l.dataset, l.at as Vec3) : (l.at as Vec3)) : pos[pos.length - 1];
      const entity = new Entity({
        id: `element-${el.id}`,
        position: new ConstantPositionProperty(at),
        // Labels and points stay visible over the points (the data would hide what the user marked).
        label: l ? {
          text: l.detail ? `${l.title}\n${l.detail}` : l.title, font: '13px sans-serif', fillColor: Color.WHITE, outlineColor: Color.BLACK,
          outlineWidth: 3, style: LabelStyle.FILL_AND_OUTLINE, verticalOrigin: VerticalOrigin.BOTTOM, pixelOffset: new Cartesian2(0, -8),
          disableDepthTestDistance: Number.POSITIVE_INFINITY, heightReference: HeightReference.NONE,
        } : undefined,
        point: shape.kind === 'point' ? { pixelSize: 8, color, outlineColor: Color.BLACK, outlineWidth: 1, disableDepthTestDistance: Number.POSITIVE_INFINITY } : undefined,
        polyline: shape.kind !== 'point' ? {
          positions: shape.kind === 'polygon' ? [...pos, pos[0]] : pos, width: 2, material: color, depthFailMaterial: color.withAlpha(0.5), arcType: ArcType.NONE,
        } : undefined,
        polygon: shape.kind === 'polygon' ? { hierarchy: new PolygonHierarchy(pos), perPositionHeight: true, material: color.withAlpha(0.25) } : undefined,
      });
      this.entities.push(this.collection.add(entity));
    }
  }

  destroy(): void {
    this.off();
    for (const e of this.entities) this.collection.remove(e);
    this.entities.length = 0;
  }
}
