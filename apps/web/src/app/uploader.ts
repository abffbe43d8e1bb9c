/**
 * Uploads over tus (`/api/uploads`), one file at a time, and the ingest each finished upload starts.
 *
 * Resuming: tus-js-client stores each upload's URL in localStorage under a fingerprint of the file (name,
 * type, size, modification time, endpoint). A dropped connection is retried with backoff, and when the
 * browser comes back online the upload goes on from the offset the server reports (HEAD); after a page
 * reload the stored uploads are listed and picking the same file again resumes it where it stopped.
 *
 * Integrity: the server verifies a `sha256` of the whole file when one is given, but Web Crypto has no
 * streaming digest, so hashing means holding the file in memory: done only for files up to HASH_LIMIT. Bigger
 * files rely on tus itself: every PATCH carries its Upload-Offset, the server appends only at the offset it
 * holds and answers the new one, so a lost or repeated chunk is detected, and the ingest validates the LAS
 * structure (counts, lengths) of what arrived.
 */
import { Upload, defaultOptions, type DetailedError, type PreviousUpload } from 'tus-js-client';
import { api, requestHeaders } from './session.ts';

export const uploadSettings = {
  /** Bytes per PATCH: big enough for throughput, small enough that a dropped connection loses little. */
  chunkSize: 16 * 2 ** 20,
  /** Waits between retries of a failed request; then the upload pauses until the browser is online again. */
  retryDelays: [0, 1000, 3000, 5000, 10_000, 20_000],
  pollMs: 1000,
};
const HASH_LIMIT = 64 * 2 ** 20;

export type UploadStatus = 'uploading' | 'verifying' | 'queued' | 'ingesting' | 'published' | 'failed' | 'cancelled';

/** GET /api/uploads/:id (H1's upload API). */
export interface UploadState {
  id: string; filename: string; size: number; offset: number; status: UploadStatus; stage?: string;
  pointsDone?: number; pointsTotal?: number; pointsPerSecond?: number; etaSeconds?: number; dataset?: string;
  error?: { code: string; message: string };
}

export interface Job {
  file: File;
  metadata: Record<string, string>;
  phase: 'waiting' | 'uploading' | 'offline' | 'processing' | 'published' | 'failed' | 'cancelled';
  sent: number;
  /** Bytes per second over the last seconds. */
  rate: number;
  /** Bytes already on the server when this tab started (a resumed upload). */
  resumedAt: number | null;
  id: string | null;
  state: UploadState | null;
  error: string | null;
  tus?: Upload;
  onChange: () => void;
}

const jobs: Job[] = [];
let listeners: (() => void)[] = [];
export function onUploadsChange(f: () => void): () => void {
  listeners.push(f);
  return () => { listeners = listeners.filter((x) => x !== f); };
}
const changed = (j?: Job) => { j?.onChange(); listeners.forEach((f) => f()); };
export const uploadJobs = (): readonly Job[] => jobs;

/** Uploads this browser started and did not finish (stored by tus-js-client), for the list after a reload. */
export async function unfinishedUploads(): Promise<PreviousUpload[]> {
  try { return await defaultOptions.urlStorage.findAllUploads(); } catch { return []; }
}
/** Drop an unfinished upload: here (the stored URL) and on the server (a tus DELETE frees its bytes). */
export async function forgetUpload(p: PreviousUpload): Promise<void> {
  await defaultOptions.urlStorage.removeUpload(p.urlStorageKey);
  if (p.uploadUrl) await Upload.terminate(p.uploadUrl, { headers: requestHeaders() }).catch(() => {});
}
export const uploadIdOf = (url: string | null) => (url ? decodeURIComponent(url.replace(/\/+$/, '').split('/').pop() ?? '') : null);

async function sha256Hex(file: File): Promise<string | null> {
  if (file.size > HASH_LIMIT || !crypto.subtle) return null;
  const d = new Uint8Array(await crypto.subtle.digest('SHA-256', await file.arrayBuffer()));
  return [...d].map((b) => b.toString(16).padStart(2, '0')).join('');
}

/** The server's message of a failed tus request (JSON error, else the body, else the status), in words. */
function tusError(e: Error | DetailedError): string {
  const res = (e as DetailedError).originalResponse;
  if (!res) return `The connection to the server was lost (${e.message.split('\n')[0]})`;
  const status = res.getStatus();
  let msg = '';
  try { const b = JSON.parse(res.getBody()); msg = b?.error?.message ?? b?.message ?? ''; } catch { msg = res.getBody()?.slice(0, 300) ?? ''; }
  if (status === 413) return `Over your storage quota: ${msg || 'the file does not fit'}`;
  if (status === 401 || status === 403) return `Not allowed: ${msg || 'sign in again'}`;
  return msg ? `${msg} (HTTP ${status})` : `HTTP ${status}`;
}

/** Retry what a retry can fix: no answer at all, a server error, a lock held by the previous request. */
function retryable(e: DetailedError): boolean {
  const s = e.originalResponse?.getStatus() ?? 0;
  return s === 0 || s >= 500 || s === 409 || s === 423;
}

export function addUpload(file: File, metadata: Record<string, string>, onChange: () => void): Job {
  const j: Job = { file, metadata, phase: 'waiting', sent: 0, rate: 0, resumedAt: null, id: null, state: null, error: null, onChange };
  jobs.push(j);
  changed(j);
  void pump();
  return j;
}

let running = false;
/** One upload at a time: on one link, parallel uploads only share the bandwidth and all finish late. */
async function pump(): Promise<void> {
  if (running) return;
  running = true;
  try {
    for (let j = jobs.find((x) => x.phase === 'waiting'); j; j = jobs.find((x) => x.phase === 'waiting')) await send(j);
  } finally { running = false; }
}

async function send(j: Job): Promise<void> {
  j.phase = 'uploading';
  changed(j);
  const sha = await sha256Hex(j.file).catch(() => null);
  if (sha) j.metadata = { ...j.metadata, sha256: sha };
  let last = { t: performance.now(), b: 0 };
  await new Promise<void>((resolve) => {
    const up = new Upload(j.file, {
      endpoint: '/api/uploads',
      chunkSize: uploadSettings.chunkSize,
      retryDelays: uploadSettings.retryDelays,
      metadata: j.metadata,
      storeFingerprintForResuming: true,
      removeFingerprintOnSuccess: true,
      // The token is read per request: a session renewed meanwhile is picked up.
      onBeforeRequest: (req) => { for (const [k, v] of Object.entries(requestHeaders())) req.setHeader(k, v); },
      onShouldRetry: (e) => retryable(e),
      onUploadUrlAvailable: () => { j.id = uploadIdOf(up.url); changed(j); },
      onProgress: (sent) => {
        const now = performance.now();
        if (j.resumedAt === null) { j.resumedAt = sent; last = { t: now, b: sent }; }
        if (now - last.t > 500) { const r = ((sent - last.b) * 1000) / (now - last.t); j.rate = j.rate ? j.rate * 0.5 + r * 0.5 : r; last = { t: now, b: sent }; }
        j.sent = sent;
        if (j.phase === 'offline') j.phase = 'uploading';
        changed(j);
      },
      onSuccess: () => { j.sent = j.file.size; j.phase = 'processing'; changed(j); resolve(); void watch(j); },
      onError: (e) => {
        const lost = !(e as DetailedError).originalResponse;
        j.error = tusError(e);
        if (lost) {
          // Out of retries without an answer: wait for the network, then go on from the server's offset.
          j.phase = 'offline';
          changed(j);
          const again = () => { j.error = null; j.phase = 'uploading'; changed(j); up.start(); };
          if (navigator.onLine) setTimeout(again, 5000); else window.addEventListener('online', again, { once: true });
        } else {
          j.phase = 'failed';
          changed(j);
          resolve();
        }
      },
    });
    j.tus = up;
    up.findPreviousUploads().then((prev) => {
      if (prev.length) up.resumeFromPreviousUpload(prev[0]);
      up.start();
    }, () => up.start());
  });
}

/** Follow the ingest of an uploaded file until it is published, failed or cancelled. */
export async function watch(j: Job): Promise<void> {
  if (!j.id) { j.phase = 'failed'; j.error = 'The server gave the upload no address'; changed(j); return; }
  for (;;) {
    try {
      const s = await api<UploadState>(`/api/uploads/${encodeURIComponent(j.id)}`);
      j.state = s;
      if (s.status === 'published') { j.phase = 'published'; changed(j); return; }
      if (s.status === 'failed' || s.status === 'cancelled') { j.phase = s.status; j.error = s.error?.message ?? `The upload was ${s.status}`; changed(j); return; }
      j.error = null;
    } catch (e) {
      j.error = `Waiting for the server: ${(e as Error).message}`;
    }
    changed(j);
    await new Promise((r) => setTimeout(r, uploadSettings.pollMs));
  }
}

/** Cancel: stop sending and tell the server to drop what it has (a tus DELETE), or cancel the ingest. */
export async function cancelUpload(j: Job): Promise<void> {
  const was = j.phase;
  j.phase = 'cancelled';
  changed(j);
  if (was === 'processing' && j.id) await api(`/api/uploads/${encodeURIComponent(j.id)}`, { method: 'DELETE' }).catch(() => {});
  else await j.tus?.abort(true).catch(() => {});
}

/** Ingests started by this user earlier (another tab, before a reload): followed like new ones. */
export async function adoptServerUploads(onChange: () => void): Promise<void> {
  let list: UploadState[] = [];
  try {
    const r = await api<{ uploads: UploadState[] } | UploadState[]>('/api/uploads');
    list = Array.isArray(r) ? r : r.uploads ?? [];
  } catch { return; }
  for (const s of list) {
    if (!['verifying', 'queued', 'ingesting'].includes(s.status) || jobs.some((j) => j.id === s.id)) continue;
    const j: Job = { file: new File([], s.filename), metadata: { filename: s.filename }, phase: 'processing', sent: s.size, rate: 0, resumedAt: s.size, id: s.id, state: s, error: null, onChange };
    jobs.push(j);
    void watch(j);
  }
  changed();
}
