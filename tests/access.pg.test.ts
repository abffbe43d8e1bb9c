/** tests/access.test.ts on PostgreSQL: the same suite, its access database in a PostgreSQL of its own (tests/db-fixture.ts). */
import { usePostgres } from './db-fixture.ts';

usePostgres();
await import('./access.test.ts');
