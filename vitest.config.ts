import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vitest/config';

export default defineConfig({
  // As in apps/web/vite.config.ts: `cesium` is its engine (apps/web/src/globe/cesium.ts says why).
  resolve: { alias: [{ find: /^cesium$/, replacement: fileURLToPath(new URL('./apps/web/src/globe/cesium.ts', import.meta.url)) }] },
  test: {
    include: ['tests/**/*.test.ts', 'packages/*/test/**/*.test.ts', 'apps/*/test/**/*.test.ts', 'playwright/**/*.test.ts'],
    testTimeout: 120_000,
    hookTimeout: 120_000,
    pool: 'forks',
    maxWorkers: 2,
  },
});
