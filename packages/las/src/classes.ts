/**
 * ASPRS classification names (LAS 1.4 R15 classes 0-7, 9-11, 13-18; 8, model key-point, and 12, overlap, as LAS
 * 1.2 named them: files still use them): the one list `vantage info` and the viewer's legend show. No imports, no Node APIs: the web
 * viewer imports this file alone (`@vantage/las/classes`).
 */
export const ASPRS_CLASS_NAMES: Readonly<Record<number, string>> = {
  0: 'Never classified',
  1: 'Unclassified',
  2: 'Ground',
  3: 'Low vegetation',
  4: 'Medium vegetation',
  5: 'High vegetation',
  6: 'Building',
  7: 'Low point (noise)',
  8: 'Key point',
  9: 'Water',
  10: 'Rail',
  11: 'Road surface',
  12: 'Overlap',
  13: 'Wire guard',
  14: 'Wire conductor',
  15: 'Transmission tower',
  16: 'Wire connector',
  17: 'Bridge deck',
  18: 'High noise',
};
