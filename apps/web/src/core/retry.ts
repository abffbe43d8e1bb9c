/**
 * Retries of what failed to load (a node, a layer payload, a hierarchy page): again after 1, 2, 4 s, then
 * given up (a node or a page is then drawn as a leaf, a layer as no data). Transient server or network
 * trouble heals by itself; a lasting one costs three requests per thing, not a request per frame.
 */
export const RETRIES = 3;
export const retryDelayMs = (attempt: number) => 1000 * 2 ** (attempt - 1);

/** setTimeout's shape, so that tests can run the schedule on a clock of their own. */
export type Timer = (f: () => void, ms: number) => unknown;

export class RetryTimer {
  /** Retries waiting for their time: a cloud is not settled while one is due. */
  due = 0;

  /** `onDue` runs after every retry's action (the cloud's onChange: traverse again). */
  constructor(private readonly onDue: () => void, private readonly timer: Timer = (f, ms) => setTimeout(f, ms)) {}

  /**
   * After failure number `failures` (1-based): runs `again` when that attempt's delay has passed and returns
   * true, or returns false when the attempts are used up.
   */
  retry(failures: number, again: () => void): boolean {
    if (failures > RETRIES) return false;
    this.due++;
    this.timer(() => { this.due--; again(); this.onDue(); }, retryDelayMs(failures));
    return true;
  }
}
