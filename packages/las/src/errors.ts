/** Error raised for any malformed, truncated or unsupported LAS/LAZ file. */
export class LasError extends Error {
  readonly file: string;
  readonly field: string;
  readonly problem: string;
  constructor(file: string, field: string, problem: string) {
    super(`${file}: ${field}: ${problem}`);
    this.name = 'LasError';
    this.file = file;
    this.field = field;
    this.problem = problem;
  }
}

/**
 * A problem that does not stop reading (stale bounds, counts that lie): the same "file: field: problem"
 * form as LasError, so a warning always names the file and the field.
 */
export function lasWarning(file: string, field: string, problem: string): string {
  return `${file}: ${field}: ${problem}`;
}
