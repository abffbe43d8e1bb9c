/** The engine's public types (the agreed interface of @vantage/panorama; PanoramaView is projection.ts's). */
import type { DatasetMeta, LayerMeta } from '@vantage/store';
import type { RampName, StyleName } from '@vantage/styles';
import type { PanoramaView } from './projection.ts';

export type { PanoramaView };

/** One dataset version and its layers (from the tile catalog). */
export interface PanoramaDataset { meta: DatasetMeta; layers: LayerMeta[] }

export interface PanoramaStyle {
  style: StyleName;
  ramp: RampName;
  /** Style 'attribute': a dimension ('intensity', 'gpsTime', an extra dimension) or '<layer>.<attr>'. */
  attribute?: string;
  /** Style 'classification': 'classification' (default) or '<layer>.<attr>' (e.g. 'classes.classification'). */
  classAttr?: string;
  /** Hidden classes (not drawn, in every style, as in the viewer). */
  hidden: number[];
  valueRange?: [number, number];
  intensityRange?: [number, number];
  elevRange?: [number, number];
  /** Attribute style: hide values outside valueRange (and points without a value). */
  clip?: boolean;
}

export interface RenderRequest extends PanoramaView {
  /** Drawn together: one LOD selection over all of them, one budget. The frame is the first one's CRS. */
  datasets: PanoramaDataset[];
  style: PanoramaStyle;
  shape: 'round' | 'square';
  size: number;
  edl: { strength: number; radius: number } | null;
  /** Most points drawn (the roots are drawn whatever it is). */
  budget: number;
  background: [number, number, number];
}

export type Stage = 'select' | 'load' | 'colour' | 'raster' | 'edl' | 'total';

/** The buffers are views of SharedArrayBuffers (written in place by the raster threads). */
export interface Rendered {
  view: PanoramaView;
  /** RGB8, W·H·3. */
  color: Uint8Array;
  /** Metres from the eye, 0 = no point. */
  depth: Float32Array;
  /** 0 = no point; k names the batch with idBase < k ≤ idBase + count, index k − idBase − 1 (idLookup). */
  id: Uint32Array;
  batches: { dataset: string; node: string; idBase: number; count: number }[];
  stats: { points: number; nodes: number; loadedNodes: number; seconds: Record<Stage, number> };
}

/**
 * Bad input the caller can fix (an attribute no drawn dataset has, a dataset that cannot be placed in the
 * frame, a point that is not there): the HTTP layer answers 400 naming `param`.
 */
export class PanoramaInputError extends Error {
  constructor(readonly param: string, message: string) {
    super(message);
    this.name = 'PanoramaInputError';
  }
}
