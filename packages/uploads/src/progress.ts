/**
 * An ingest's progress as the status API shows it: one pointsDone figure over all phases (each phase stands
 * for a share of the whole), points per second and the time left, written to the upload's row at most twice
 * a second and at every change of phase. It runs where the ingest runs (the ingest thread), on its own
 * connection to the uploads database; a cancel (the row turned 'cancelled', through any server process)
 * stops the ingest at its next progress step.
 */
import type { IngestProgress } from '@vantage/lod';
import type { UploadsDb } from './db.ts';
import { UploadError } from './verify.ts';

const PHASE_SPAN: Record<IngestProgress['phase'], [number, number]> = {
  scan: [0, 0.05], distribute: [0.05, 0.55], split: [0.55, 0.6], build: [0.6, 0.95], top: [0.95, 0.97], thumbnail: [0.97, 0.99], publish: [0.99, 1],
};

/**
 * The ingest calls it synchronously; the database is asynchronous: a write runs in the background (a beat is
 * skipped while the previous one is in flight). A cancel stops the ingest at the next step on sqlite (read
 * synchronously, statusNow), at the step after the write that found it on PostgreSQL.
 * `flush()` waits for the write in flight (before the connection closes).
 */
export function progressWriter(db: UploadsDb, id: string, total: number): ((p: IngestProgress) => void) & { flush(): Promise<void> } {
  const t0 = performance.now();
  let lastWrite = 0;
  let lastPhase = '';
  let cancelled = false;
  let writing: Promise<void> | null = null;
  const write = async (fields: Parameters<UploadsDb['update']>[1]): Promise<void> => {
    if (await db.update(id, fields, ['ingesting'])) return;
    const cur = await db.get(id);
    if (!cur || cur.status === 'cancelled') cancelled = true;
  };
  const report = (p: IngestProgress): void => {
    if (cancelled) throw new UploadError('cancelled', 'cancelled by the user');
    const now = performance.now();
    if (p.phase === lastPhase && now - lastWrite < 500) return;
    const status = db.statusNow(id);
    if (status === null || status === 'cancelled') throw new UploadError('cancelled', 'cancelled by the user');
    if (writing) return;
    lastWrite = now;
    lastPhase = p.phase;
    const [a, b] = PHASE_SPAN[p.phase];
    const done = Math.round((a + (b - a) * (p.total > 0 ? Math.min(1, p.done / p.total) : 0)) * total);
    const secs = (now - t0) / 1000;
    const pps = secs > 0.2 && done > 0 ? done / secs : null;
    writing = write({
      stage: p.phase, pointsDone: done, pointsTotal: total,
      pointsPerSecond: pps === null ? null : Math.round(pps), etaSeconds: pps ? Math.round(((total - done) / pps) * 10) / 10 : null,
    }).catch(() => undefined).finally(() => (writing = null));
  };
  return Object.assign(report, { flush: async () => { while (writing) await writing; } });
}
