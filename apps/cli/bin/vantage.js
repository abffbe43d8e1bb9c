#!/usr/bin/env node
// The CLI is TypeScript run through tsx, so the same sources serve the CLI, tests and workers.
import { register } from 'tsx/esm/api';

register();
const { main } = await import('../src/main.ts');
process.exitCode = await main(process.argv);
