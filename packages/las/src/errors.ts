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
