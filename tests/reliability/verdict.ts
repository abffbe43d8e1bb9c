/**
 * Outcome classes of the campaigns and the rule for what a user may be shown: one clear message naming
 * the file (and field), never a stack trace, library source or a wall of text.
 */
export type Outcome = 'ok' | 'error' | 'crash' | 'hang';
export const OUTCOMES: readonly Outcome[] = ['ok', 'error', 'crash', 'hang'];

export interface Verdict { outcome: Outcome; detail: string }

/** Why a message meant for a user is not a clean one; undefined when it is. */
export function messageProblem(msg: string, maxLength = 2000): string | undefined {
  if (msg.length > maxLength) return `a message of ${msg.length} characters`;
  if (/^\s+at .+(:\d+:\d+\)?|\(native\)|<anonymous>\)?)$/m.test(msg)) return 'a stack trace';
  if (/wasm-function\[|wasm:\/\/|node_modules[\\/]|file:\/\/\//.test(msg)) return 'library internals';
  if (/function\s*\w*\s*\([^)]*\)\s*\{|=>\s*\{|\bvar \w+\s*=|\breturn \w+\(/.test(msg)) return 'source code';
  return undefined;
}

/** The reader's verdict on an exception: a LasError with a clean message is a clean error, anything else a crash. */
export function readerVerdict(e: unknown, isLasError: (e: unknown) => boolean): Verdict {
  const err = e as Error;
  const text = `${err?.name ?? typeof e}: ${err?.message ?? String(e)}`;
  if (!isLasError(e)) return { outcome: 'crash', detail: `not a LasError: ${text.slice(0, 300)}` };
  const p = messageProblem(err.message);
  return p ? { outcome: 'crash', detail: `LasError with ${p}: ${text.slice(0, 300)}` } : { outcome: 'error', detail: err.message.slice(0, 300) };
}

/**
 * The verdict on a command's output (`vantage info`, in process): exit 0 with valid JSON on stdout is ok;
 * otherwise stderr must hold exactly one "vantage: …" line naming the file, besides "warning: …" lines.
 */
export function commandVerdict(rc: number, stdout: string, stderr: string, file: string, o: { json?: boolean; listing?: boolean } = {}): Verdict {
  // A listing (a plan's issues) is one "vantage: …" line followed by "  - …" lines.
  const lines = stderr.split('\n').filter((l) => l.trim() !== '' && !(o.listing && /^ {2}- /.test(l)));
  const bad = lines.map((l) => messageProblem(l)).find(Boolean) ?? messageProblem(stdout, Infinity) ?? (o.listing ? messageProblem(stderr, Infinity) : undefined);
  if (bad) return { outcome: 'crash', detail: `output holds ${bad}: ${(stderr || stdout).slice(0, 300)}` };
  const errors = lines.filter((l) => !/^(vantage: )?warning: /.test(l));
  if (rc === 0) {
    if (errors.length) return { outcome: 'crash', detail: `exit 0 with unexpected stderr: ${errors[0]!.slice(0, 300)}` };
    if (o.json !== false) {
      try { JSON.parse(stdout); } catch { return { outcome: 'crash', detail: `exit 0 but stdout is not JSON: ${stdout.slice(0, 200)}` }; }
    }
    return { outcome: 'ok', detail: '' };
  }
  if (errors.length !== 1) return { outcome: 'crash', detail: `exit ${rc} with ${errors.length} error lines: ${errors.join(' | ').slice(0, 300)}` };
  const line = errors[0]!;
  if (!line.startsWith('vantage: ')) return { outcome: 'crash', detail: `exit ${rc}, error line not "vantage: …": ${line.slice(0, 300)}` };
  if (!line.includes(file)) return { outcome: 'crash', detail: `exit ${rc}, error does not name the file: ${line.slice(0, 300)}` };
  return { outcome: 'error', detail: line.slice(0, 300) };
}

/** The worse of two verdicts (crash > hang > error > ok). */
export function worst(a: Verdict, b: Verdict): Verdict {
  const rank: Record<Outcome, number> = { ok: 0, error: 1, hang: 2, crash: 3 };
  return rank[b.outcome] > rank[a.outcome] ? b : a;
}
