/** [minx, miny, maxx, maxy] of interleaved xyz (Infinity / -Infinity when empty). */
export function xyBounds(xyz: Float64Array): [number, number, number, number] {
  const n = Math.floor(xyz.length / 3);
  let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
  for (let i = 0; i < n; i++) {
    const x = xyz[3 * i], y = xyz[3 * i + 1];
    if (x < x0) x0 = x;
    if (x > x1) x1 = x;
    if (y < y0) y0 = y;
    if (y > y1) y1 = y;
  }
  return [x0, y0, x1, y1];
}
