/**
 * What the two-epoch change nodes (filters.m3c2, filters.c2c) share: the checks of their inputs when the
 * plan opens (one CRS, overlapping bounds), and collecting both streams into float64 coordinates relative
 * to one origin, the `before` packages kept for replay. Results are computed only once both streams are
 * complete, so they cannot depend on package sizes.
 */
import type { CrsInfo } from '@vantage/las';
import { crsUnits, type CrsUnits } from '@vantage/store';
import type { PackageSpool } from '../spool.ts';
import type { NodeIO, StreamInfo, Vec3 } from '../types.ts';

/** How a CRS reads in messages, and what two CRSs must share to be the same. */
function crsName(c: CrsInfo): string {
  if (c.epsg) return `EPSG:${c.epsg}${c.verticalEpsg ? `+${c.verticalEpsg}` : ''}`;
  const name = /^[A-Z_]+\["([^"]+)"/.exec(c.wkt ?? '')?.[1];
  return name ? `"${name}"` : c.wkt ? 'a WKT CRS' : 'no CRS';
}

const crsKey = (c: CrsInfo): string | undefined => (c.epsg ? `${c.epsg}/${c.verticalEpsg ?? ''}` : c.wkt?.replace(/\s+/g, '') || undefined);

/**
 * Refuses epochs in different CRSs (the pipeline has no transform between them) and epochs whose XY bounds
 * do not meet; returns the units of the CRS and warnings (e.g. horizontal and vertical units that differ).
 * Messages name the node and its input ports.
 */
export function checkEpochs(node: string, before: StreamInfo, after: StreamInfo): { units: CrsUnits; warnings: string[] } {
  const fail = (m: string): never => { throw new Error(`node ${node}: ${m}`); };
  const kb = crsKey(before.crs), ka = crsKey(after.crs);
  const warnings: string[] = [];
  if (kb && ka && kb !== ka) {
    fail(`input "before" is in ${crsName(before.crs)} and input "after" in ${crsName(after.crs)}: both epochs must be in one CRS (reproject one of them first; the pipeline does not transform between CRSs)`);
  }
  if (!kb !== !ka) warnings.push(`input "${kb ? 'after' : 'before'}" has no CRS; it is taken to be in the other's (${crsName(kb ? before.crs : after.crs)})`);
  const fmt = (s: StreamInfo) => `x ${s.min[0]}..${s.max[0]}, y ${s.min[1]}..${s.max[1]}`;
  if (!before.pointCount) fail('input "before" carries no points');
  if (!after.pointCount) fail('input "after" carries no points');
  if (Math.max(before.min[0], after.min[0]) > Math.min(before.max[0], after.max[0]) || Math.max(before.min[1], after.min[1]) > Math.min(before.max[1], after.max[1])) {
    fail(`the epochs do not overlap: input "before" covers ${fmt(before)}, input "after" ${fmt(after)} (same site, same CRS?)`);
  }
  const units = crsUnits(kb ? before.crs : after.crs);
  if (units.horizontal.metres !== units.vertical.metres) {
    warnings.push(`horizontal (${units.horizontal.name}) and vertical (${units.vertical.name}) units differ: distances along tilted normals mix both, as in CloudCompare and PDAL`);
  }
  return { units, warnings };
}

/** Float64Array in shared memory: kernel workers read the epochs without a copy. */
const sharedF64 = (n: number) => new Float64Array(new SharedArrayBuffer(8 * n));

/** Growing float64 xyz (interleaved), sized by the announced count. */
class XyzBuffer {
  xyz: Float64Array;
  n = 0;
  constructor(expected: number) {
    this.xyz = sharedF64(3 * Math.max(16, expected));
  }
  reserve(m: number): void {
    if (3 * (this.n + m) <= this.xyz.length) return;
    const b = sharedF64(Math.max(2 * this.xyz.length, 3 * (this.n + m)));
    b.set(this.xyz.subarray(0, 3 * this.n));
    this.xyz = b;
  }
  take(): Float64Array {
    return this.xyz.subarray(0, 3 * this.n);
  }
}

/**
 * Reads both inputs at once into local float64 xyz (real coordinate minus `origin`, each epoch with its own
 * scale and offset); `before` packages also go to `spool`, in order.
 */
export async function collectEpochs(io: NodeIO, origin: Vec3, spool: PackageSpool): Promise<[Float64Array, Float64Array]> {
  const read = async (port: 'before' | 'after'): Promise<Float64Array> => {
    const info = io.inputs[port];
    const buf = new XyzBuffer(info.pointCount);
    const [sx, sy, sz] = info.scale, [ox, oy, oz] = info.offset;
    const gx = ox - origin[0], gy = oy - origin[1], gz = oz - origin[2];
    for await (const pkg of io.input(port)) {
      if (pkg.start !== buf.n) throw new Error(`input "${port}": packages out of order (expected one starting at point ${buf.n}, got ${pkg.start})`);
      buf.reserve(pkg.count);
      const { X, Y, Z } = pkg, a = buf.xyz;
      for (let i = 0, j = 3 * buf.n; i < pkg.count; i++, j += 3) {
        a[j] = X[i] * sx + gx; a[j + 1] = Y[i] * sy + gy; a[j + 2] = Z[i] * sz + gz;
      }
      buf.n += pkg.count;
      if (port === 'before') spool.put(pkg);
    }
    if (port === 'before' && buf.n !== info.pointCount) throw new Error(`input "before" announced ${info.pointCount} points but carried ${buf.n}`);
    return buf.take();
  };
  return Promise.all([read('before'), read('after')]);
}
