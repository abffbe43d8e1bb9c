/**
 * A variable length record as written: the one home of its fields (this package is the lowest that handles
 * VLRs; @vantage/las's `Vlr` adds where a read record lay in its file). No imports: @vantage/las's types, which
 * the browser's codec reaches, import this file alone (`@vantage/laz-encode/vlr`).
 */
export interface Vlr {
  userId: string;
  recordId: number;
  description: string;
  data: Uint8Array;
  extended: boolean;
}
