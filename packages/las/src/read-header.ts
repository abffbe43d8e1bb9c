/** Header + VLRs (+ EVLRs) of a file on disk: the Node side of parseHeader (header.ts stays free of node:fs). */
import { open } from 'node:fs/promises';
import { parseHeader, type LasHeader } from './header.ts';

/** Header + VLRs (+ EVLRs) only; fast. */
export async function readHeader(path: string): Promise<LasHeader> {
  const fh = await open(path, 'r');
  try {
    const st = await fh.stat();
    return await parseHeader(fh, path, st.size);
  } finally {
    await fh.close();
  }
}
