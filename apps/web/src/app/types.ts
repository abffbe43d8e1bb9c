/** Shapes the app shell reads from the API, and what its pages and dialogs share (the context). */
import type { Viewer } from '../viewer.ts';

export interface Workspace {
  id: string; ownerId: string; name: string; description: string; renderConfig: Record<string, unknown>;
  version: number; created: string; updated: string; datasets: string[]; level?: string;
}

/**
 * An item of GET /api/datasets. The library fields (owner … createdAt) come with the upload work of this
 * issue: each may be missing on an older server, and the cards show what is there.
 */
export interface DatasetItem {
  id: string; name: string; pointCount: number; bytes: number; min: number[]; max: number[];
  crs: { epsg?: number; wkt?: string; name?: string; source?: string } | string | null;
  /** The owner's user id, and their username to show. */
  owner?: string | null; ownerName?: string | null;
  /** Whether anyone may view it (the rights' public flag); the card's Public / Private badge. */
  public?: boolean;
  areaM2?: number | null; points?: number; thumbnail?: string | null; createdAt?: string | null;
  footprint?: number[]; frame?: string;
}

export interface AppContext {
  viewer: Viewer;
  root: HTMLElement;
  /** Open a dataset in the viewer; `extra` are more hash parameters (style=attribute&attr=…). */
  openDataset(id: string, extra?: string): void;
  openWorkspace(id: string): void;
  showLibrary(): void;
  /** The workspace the viewer shows (a #ws= or a share link), null otherwise. */
  workspace: Workspace | null;
  /** The scope of the share link the tab was opened with, if any. */
  shareScope: 'view' | 'edit' | null;
  /** The dataset the viewer shows, null on the library page. */
  dataset(): string | null;
  /** Tell the top bar and the library that something changed (a dataset published, a workspace renamed). */
  refresh(): void;
  /** The Globe / 3D switch (globe/load.ts), shown in the top bar while the viewer is. */
  viewSwitch?: HTMLElement;
}
