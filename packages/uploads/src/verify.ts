/**
 * What a finished upload must pass before an ingest starts: the checksum the client announced, and a
 * LAS/LAZ header (and LAZ chunk table) that agrees with the bytes. Each failure is an UploadError whose
 * message names the file as the user called it, the field and the problem — never the server's path.
 */
import { createHash } from 'node:crypto';
import fs from 'node:fs';
import { LasError, openPointFile } from '@vantage/las';

export type UploadErrorCode =
  | 'not_las' | 'truncated' | 'header_mismatch' | 'invalid_file' | 'checksum_mismatch' | 'ingest_failed' | 'interrupted' | 'cancelled' | 'expired';

export class UploadError extends Error {
  constructor(readonly code: UploadErrorCode, message: string) {
    super(message);
    this.name = 'UploadError';
  }
}

/** A message about the file at `file` with its server path replaced by the name the user gave it. */
export function asUserFile(message: string, file: string, filename: string): string {
  return message.split(file).join(filename);
}

/** sha256 of the whole file, read as a stream (multi-GB files never sit in memory); `cancelled` is asked between reads. */
export async function sha256Of(file: string, cancelled: () => boolean = () => false): Promise<string> {
  const h = createHash('sha256');
  for await (const chunk of fs.createReadStream(file, { highWaterMark: 4 << 20 })) {
    if (cancelled()) throw new UploadError('cancelled', 'cancelled');
    h.update(chunk as Buffer);
  }
  return h.digest('hex');
}

export interface Verified {
  pointCount: number;
  warnings: string[];
}

/**
 * Opens the file as LAS/LAZ: header, VLRs and (LAZ) chunk table. A header whose point count the records do
 * not bear out is refused here, although the reader would go on with what is there: an upload whose header
 * lies is a broken copy, and publishing part of it would look like success.
 */
export async function verifyPointFile(file: string, filename: string): Promise<Verified> {
  let r;
  try {
    r = await openPointFile(file);
  } catch (e) {
    if (!(e instanceof LasError)) throw e;
    const message = `${filename}: ${e.field}: ${asUserFile(e.problem, file, filename)}`;
    if (e.field === 'signature') throw new UploadError('not_las', `${message} (not a LAS or LAZ file)`);
    if (/truncat|past the end|outside the (file|point data)|beyond the end/i.test(e.problem)) throw new UploadError('truncated', message);
    if (e.field === 'pointCount') throw new UploadError('header_mismatch', message);
    throw new UploadError('invalid_file', message);
  }
  try {
    const h = r.header;
    if (h.pointCount !== h.headerPointCount) {
      const w = r.warnings.find((x) => x.includes(': pointCount: '));
      const text = w ? asUserFile(w, file, filename) : `${filename}: pointCount: header says ${h.headerPointCount} points but the file holds ${h.pointCount}`;
      throw new UploadError(h.pointCount < h.headerPointCount ? 'truncated' : 'header_mismatch', text);
    }
    return { pointCount: h.pointCount, warnings: r.warnings.map((w) => asUserFile(w, file, filename)) };
  } finally {
    await r.close();
  }
}
