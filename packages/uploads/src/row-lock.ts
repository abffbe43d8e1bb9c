/**
 * The tus lock of an upload across replicas (cluster mode with the bytes in object storage). @tus/server takes a
 * lock around each HEAD and PATCH so that two requests never write one upload at once; its MemoryLocker knows
 * this process's requests only, and with shared bytes the second request may reach another replica (a client
 * that gave up on a stalled PATCH and resumed elsewhere while the first still runs): two writers of one S3
 * multipart upload would both take its short part (`.part`) and write the same part number. So the lock is a
 * lease in the upload's row (`lock_owner`, `lock_until`): taken by a conditional UPDATE, renewed while held (a
 * PATCH may take minutes), given back at the end; a holder that died leaves it to run out (LOCK_LEASE_MS).
 * As MemoryLocker, a holder in this process is asked to let go (`requestRelease`) when another request waits.
 */
import { randomUUID } from 'node:crypto';
import type { Lock, Locker, RequestRelease } from '@tus/server';
import type { UploadsDb } from './db.ts';

/** How long a lock holds without renewal (renewed every third of it while its request runs). */
export const LOCK_LEASE_MS = 30_000;
/** How long a request waits for the lock before tus's lock timeout (MemoryLocker's default). */
export const LOCK_WAIT_MS = 30_000;
/** Between two tries of a lock held elsewhere. */
const RETRY_MS = 50;

export class UploadRowLocker implements Locker {
  /** This process's holders, by upload id: asked to let go when another request of this process waits. */
  readonly held = new Map<string, { owner: string; release: RequestRelease }>();

  constructor(readonly db: UploadsDb, readonly idOf: (tusId: string) => string, readonly timeoutError: unknown, readonly waitMs = LOCK_WAIT_MS) {}

  newLock(tusId: string): Lock {
    return new RowLock(this, this.idOf(tusId));
  }
}

class RowLock implements Lock {
  private readonly owner = randomUUID();
  private renewal: NodeJS.Timeout | undefined;

  constructor(private readonly locker: UploadRowLocker, private readonly id: string) {}

  async lock(stop: AbortSignal, requestRelease: RequestRelease): Promise<void> {
    const { db, held } = this.locker;
    const until = Date.now() + this.locker.waitMs;
    for (;;) {
      if (await db.lock(this.id, this.owner, LOCK_LEASE_MS)) break;
      await held.get(this.id)?.release();
      if (stop.aborted || Date.now() > until) throw this.locker.timeoutError;
      await new Promise((r) => setTimeout(r, RETRY_MS));
    }
    held.set(this.id, { owner: this.owner, release: requestRelease });
    this.renewal = setInterval(() => void db.lock(this.id, this.owner, LOCK_LEASE_MS).catch(() => false), LOCK_LEASE_MS / 3).unref();
  }

  async unlock(): Promise<void> {
    clearInterval(this.renewal);
    if (this.locker.held.get(this.id)?.owner === this.owner) this.locker.held.delete(this.id);
    await this.locker.db.unlock(this.id, this.owner);
  }
}
