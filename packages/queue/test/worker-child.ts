/** A queue worker in its own process: 'hang' takes a job and never finishes it (until killed); 'echo' answers. */
import { startQueueWorker } from '../src/index.ts';

const [redis, name, mode] = process.argv.slice(2);
await startQueueWorker({
  redis, name,
  handlers: {
    echo: async (p: unknown) => {
      if (mode === 'hang') {
        process.stdout.write('running\n');
        return new Promise(() => undefined);
      }
      return { echo: p, pid: process.pid };
    },
  },
});
process.stdout.write('ready\n');
