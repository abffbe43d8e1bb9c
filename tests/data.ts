import { fileURLToPath } from 'node:url';
import path from 'node:path';

/** Repository root. */
export const REPO_ROOT = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '..');
/** Real sample data lives beside the checkout (never copied into the repo). */
export const SHARED_DATA = process.env.VANTAGE_SHARED_DATA ?? path.resolve(REPO_ROOT, '../shared/data');
export const sharedData = (rel: string): string => path.join(SHARED_DATA, rel);
