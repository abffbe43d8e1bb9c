import cliProgress from 'cli-progress';

/** A progress bar on stderr with rate and ETA; silent when stderr is not a terminal or output is JSON. */
export class Progress {
  private bar?: cliProgress.SingleBar;
  private readonly t0 = performance.now();

  constructor(label: string, total: number, unit: string, enabled: boolean) {
    if (!enabled || !process.stderr.isTTY) return;
    this.bar = new cliProgress.SingleBar({
      stream: process.stderr,
      format: `${label.padEnd(24)} [{bar}] {percentage}% | {value}/{total} ${unit} | {rate} ${unit}/s | ETA {eta_formatted}`,
      barsize: 30,
      hideCursor: true,
      clearOnComplete: false,
      etaBuffer: 50,
      formatValue: (v, _o, type) => (type === 'value' || type === 'total' ? Number(v).toLocaleString('en-US') : String(v)),
    });
    this.bar.start(Math.max(1, total), 0, { rate: '0' });
  }

  update(done: number): void {
    if (!this.bar) return;
    const s = (performance.now() - this.t0) / 1000;
    this.bar.update(done, { rate: s > 0 ? Math.round(done / s).toLocaleString('en-US') : '0' });
  }

  stop(): void {
    this.bar?.stop();
    this.bar = undefined;
  }
}
