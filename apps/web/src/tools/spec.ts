/** What each measurement tool declares (one small module per tool): how many vertices, what it stores, shows and exports. */
import type { Vec3 } from '../api.ts';
import type { Cell } from './csv.ts';
import type { PickResult } from './host.ts';

export type Data = Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any
export type Result = Record<string, any>; // eslint-disable-line @typescript-eslint/no-explicit-any

export interface ToolContext {
  /** The dataset the vertices were picked on (volume and profile are computed on it). */
  dataset: string | null;
}

export interface MeasureSpec {
  /** Tool id (also the stored `type`, except where `data` says otherwise). */
  id: string;
  label: string;
  /** One line: what to click. */
  hint: string;
  min: number;
  max?: number;
  closed?: boolean;
  fill?: boolean;
  /** Extra inputs (volume's base, profile's width): built once, read at finish. */
  options?(): { el: HTMLElement; read(): Record<string, unknown> };
  /**
   * The measurement element's data from the vertices. Coordinates: the workspace frame (`scene`), except where
   * the data names its dataset (point, volume, profile): that dataset's CRS (`position`), which the server
   * reads the dataset's points in.
   */
  data(v: PickResult[], opts: Record<string, unknown>, ctx: ToolContext): Data;
  /** The vertices of stored data, as stored (for drawing: in the frame of `d.dataset` when it names one). */
  vertices(d: Data): Vec3[];
  /** Label lines shown in the results panel. */
  rows(d: Data, r: Result): [string, string][];
  /** The CSV rows, header first. */
  csv(d: Data, r: Result): Cell[][];
  /** Extra display (the profile's chart) in the results panel. */
  render?(into: HTMLElement, d: Data, r: Result): void;
}

export const vertexRows = (pts: Vec3[]): Cell[][] => [['vertex', 'x', 'y', 'z'], ...pts.map((p, i) => [i + 1, p[0], p[1], p[2]])];
