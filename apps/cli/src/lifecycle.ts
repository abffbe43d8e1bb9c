/**
 * How a `vantage` process ends: errors reach the user as one line (never a stack trace or library source),
 * and stop signals (SIGINT, SIGTERM, SIGHUP) let the running command wind down within a bounded time.
 * VANTAGE_DEBUG=1 adds the stacks, for developers.
 */
import os from 'node:os';

export const DEBUG = !!process.env.VANTAGE_DEBUG;

/** Signals that ask a command to stop: Ctrl+C, `kill`/systemd/Docker/Kubernetes, a closed terminal. */
export const STOP_SIGNALS = ['SIGINT', 'SIGTERM', 'SIGHUP'] as const;
export type StopSignal = (typeof STOP_SIGNALS)[number];

/** A command that was asked to stop once has this long to wind down before the process exits anyway. */
export const STOP_DEADLINE_MS = 8000;

/** The shell's convention for "ended by signal n". */
export const signalExitCode = (s: NodeJS.Signals): number => 128 + (os.constants.signals[s] ?? 15);

/** A command ended early by a stop signal; `main` exits with 128 + the signal's number. */
export class StoppedError extends Error {
  constructor(readonly signal: NodeJS.Signals, what: string, note?: string) {
    super(`${what} stopped by ${signal}${note ? `; ${note}` : ''}`);
    this.name = 'StoppedError';
  }
  get exitCode(): number {
    return signalExitCode(this.signal);
  }
}

const MAX_LINE = 400;

/**
 * What the user reads for an error: its message, without stack frames and cut to one line of bounded
 * length (a message can carry a whole library dump). Errors of our own already name file, field and
 * problem; a JavaScript error inside Vantage (TypeError, …) says it is one and how to see where.
 */
export function describeError(e: unknown): string {
  let msg: string;
  if (e instanceof Error) msg = e.message || e.name;
  else if (typeof e === 'string') msg = e;
  else {
    try {
      msg = JSON.stringify(e) ?? String(e);
    } catch {
      msg = String(e);
    }
  }
  const lines = msg.split('\n').map((l) => l.trim()).filter((l) => l && !/^at /.test(l));
  let line = lines.join('; ') || 'unknown error';
  if (line.length > MAX_LINE) line = `${line.slice(0, MAX_LINE)}…`;
  const internal = e instanceof TypeError || e instanceof RangeError || e instanceof ReferenceError;
  if (internal && !DEBUG) line += ' (an internal error: VANTAGE_DEBUG=1 shows where)';
  return line;
}

/** Writes the one line (and, with VANTAGE_DEBUG, the stack). */
export function reportError(e: unknown): void {
  writeErr(`vantage: ${describeError(e)}\n`);
  if (DEBUG && e instanceof Error && e.stack) writeErr(`${e.stack}\n`);
}

/** stderr is synchronous for files, pipes and terminals on Linux: what is written is out before an exit. */
function writeErr(text: string): void {
  try {
    process.stderr.write(text);
  } catch {
    // stderr closed: nothing to tell
  }
}

/**
 * A finished command ends its process even if a library left something open (a timer, a worker thread, a
 * socket): an error path must never hang. VANTAGE_DEBUG names what was still open.
 */
export function exitWhenDone(code: number): void {
  process.exitCode = code;
  setTimeout(() => {
    if (DEBUG) writeErr(`vantage: debug: still open after the command ended: ${process.getActiveResourcesInfo().join(', ')}\n`);
    process.exit(code);
  }, 1000).unref();
}

let commandRunning = false;
let pendingRejection: { reason: unknown } | null = null;

/**
 * A last line of defence for errors no command caught. laz-perf's emscripten glue adds handlers that rethrow
 * (Node then prints the whole minified library source and exits 7); any library may add such handlers.
 * The capture callback replaces the 'uncaughtException' event altogether, so whatever handlers exist, an
 * uncaught exception is one line and exit code 1. An unhandled rejection while a command runs is usually
 * the echo of its real failure (work still in flight rejected when its pool closed): the command's own
 * error gets a moment to be reported first.
 */
export function installFatalHandlers(): void {
  const fatal = (e: unknown): void => {
    reportError(e);
    process.exit(1);
  };
  try {
    process.setUncaughtExceptionCaptureCallback(fatal);
  } catch {
    process.prependListener('uncaughtException', fatal); // a capture callback exists already (domain)
  }
  process.prependListener('unhandledRejection', (reason) => {
    if (!commandRunning) fatal(reason);
    if (DEBUG) writeErr(`vantage: debug: unhandled rejection: ${describeError(reason)}\n`);
    if (pendingRejection) return;
    pendingRejection = { reason };
    setTimeout(() => fatal(reason), 2000).unref();
  });
}

/** Marks the command's run: see installFatalHandlers. Returns the rejection nobody handled, if any. */
export function commandStarted(): void {
  commandRunning = true;
}
export function commandEnded(): { reason: unknown } | null {
  commandRunning = false;
  return pendingRejection;
}

// ------------------------------------------------------------------------------------------- stop signals

type Stopper = (signal: NodeJS.Signals) => void;
const stoppers = new Set<Stopper>();
let stopped: { signal: NodeJS.Signals; at: number } | null = null;

/** The signal that asked this process to stop, if one did. */
export function stopRequested(): NodeJS.Signals | null {
  return stopped?.signal ?? null;
}

/** Calls `fn` on the first stop signal (at once if one came already); returns the unsubscribe function. */
export function onStop(fn: Stopper): () => void {
  if (stopped) {
    fn(stopped.signal);
    return () => {};
  }
  stoppers.add(fn);
  return () => stoppers.delete(fn);
}

/** Resolves with the signal once one asks this process to stop. */
export function untilStop(): Promise<NodeJS.Signals> {
  return new Promise((resolve) => onStop(resolve));
}

/** Ask this process to stop as a signal would (a cluster worker whose primary is gone). */
export function requestStop(signal: NodeJS.Signals): void {
  if (stopped) return;
  stopped = { signal, at: Date.now() };
  const list = [...stoppers];
  stoppers.clear();
  if (!list.length) {
    // Nothing to wind down (a short command, or one still starting): end as the signal would.
    process.exit(signalExitCode(signal));
  }
  // The command stops itself; should it not manage within the deadline, the process ends anyway.
  setTimeout(() => {
    writeErr(`vantage: still stopping ${STOP_DEADLINE_MS / 1000} s after ${signal}; exiting now\n`);
    process.exit(signalExitCode(signal));
  }, STOP_DEADLINE_MS).unref();
  for (const fn of list) fn(signal);
}

/**
 * Stop signals go to the commands that subscribed (onStop); with none, the process ends at once. A repeat
 * within a second is the same request delivered twice (the launcher forwards what the terminal also sent
 * to the whole process group) and is ignored; a later one ends the process at once.
 */
export function installSignalHandlers(): void {
  for (const s of STOP_SIGNALS) {
    process.on(s, () => {
      if (!stopped) return requestStop(s);
      if (Date.now() - stopped.at < 1000) return;
      writeErr(`vantage: ${s} again; exiting now\n`);
      process.exit(signalExitCode(s));
    });
  }
}
