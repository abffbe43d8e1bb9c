/** Dev helper: serve a store and the built viewer with the real server. `npx tsx playwright/support/serve.ts <store> [port]` */
import { createServer } from '../../apps/server/src/index.ts';
const s = await createServer({ storeDir: process.argv[2] ?? '/tmp/store' }).listen(Number(process.argv[3] ?? 8080));
console.log('listening', s.url);
