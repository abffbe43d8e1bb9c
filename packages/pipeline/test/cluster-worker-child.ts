/**
 * A queue worker process for the cluster pipeline tests and benchmark: what `vantage worker` runs for
 * pipeline packages (startQueueWorker with pipelineHandlers), with one line on stdout per job start and end
 * (`start <jobId> <attempt>` / `done <jobId> <attempt> <ms>`) so a test knows when to kill it.
 * Usage: node --import tsx cluster-worker-child.ts <redis url> <storage url> [threads] [concurrency]
 */
import { startQueueWorker } from '@vantage/queue';
import { pipelineWorker } from '../src/cluster/index.ts';

const [redis, storage, threads = '1', concurrency = '1'] = process.argv.slice(2);
const pw = pipelineWorker({ storage, threads: Number(threads) });
const w = await startQueueWorker({
  redis, concurrency: Number(concurrency), handlers: pw.handlers,
  onJob: (e) => process.stdout.write(`${e.event} ${e.jobId} ${e.attempt}${e.ms === undefined ? '' : ` ${e.ms.toFixed(1)}`}\n`),
});
process.stdout.write('worker ready\n');
process.on('SIGTERM', () => void w.close().then(() => pw.close()).then(() => process.exit(0)));
