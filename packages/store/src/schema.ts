/**
 * The catalog's schema: one migration set for both databases (`@vantage/sql`'s `Migration`). sqlite's text is
 * what catalog.sqlite files were made with (they keep their `user_version` and migrate on as before);
 * PostgreSQL's differs only where the types must: 64-bit integers (byte offsets, counts) are BIGINT,
 * coordinates DOUBLE PRECISION (PostgreSQL's REAL is 4 bytes), no WITHOUT ROWID.
 */
import type Database from 'better-sqlite3';
import type { Migration } from '@vantage/sql';
import { LAYER_MIGRATION } from './layers.ts';

const V1_SQLITE = `CREATE TABLE datasets (
     id TEXT PRIMARY KEY,
     name TEXT NOT NULL,
     meta TEXT NOT NULL,
     point_count INTEGER NOT NULL,
     node_count INTEGER NOT NULL,
     bytes INTEGER NOT NULL,
     frame TEXT NOT NULL,
     quad_key TEXT NOT NULL,
     fp_minx REAL NOT NULL, fp_miny REAL NOT NULL, fp_maxx REAL NOT NULL, fp_maxy REAL NOT NULL,
     created_at TEXT NOT NULL
   );
   CREATE INDEX datasets_quad ON datasets(frame, quad_key);
   CREATE TABLE nodes (
     dataset_id TEXT NOT NULL REFERENCES datasets(id) ON DELETE CASCADE,
     key TEXT NOT NULL,
     level INTEGER NOT NULL,
     num_points INTEGER NOT NULL,
     byte_offset INTEGER NOT NULL,
     byte_size INTEGER NOT NULL,
     minx REAL NOT NULL, miny REAL NOT NULL, minz REAL NOT NULL,
     maxx REAL NOT NULL, maxy REAL NOT NULL, maxz REAL NOT NULL,
     spacing REAL NOT NULL,
     geometric_error REAL NOT NULL,
     child_mask INTEGER NOT NULL,
     PRIMARY KEY (dataset_id, key)
   ) WITHOUT ROWID;
   CREATE TABLE ingest_jobs (
     id TEXT PRIMARY KEY,
     dataset_id TEXT NOT NULL,
     inputs TEXT NOT NULL,
     state TEXT NOT NULL CHECK (state IN ('running','done','failed')),
     started_at TEXT NOT NULL,
     finished_at TEXT,
     error TEXT
   );`;

/** sqlite → PostgreSQL types of these tables (the only differences; the statements are otherwise the same). */
const toPostgres = (sql: string): string => sql
  .replace(/\) WITHOUT ROWID;/g, ');')
  .replace(/ REAL /g, ' DOUBLE PRECISION ')
  .replace(/(point_count|node_count|bytes|num_points|byte_offset|byte_size) INTEGER/g, '$1 BIGINT');

/**
 * 3: a change counter, bumped by every commit that changes what readers see (datasets, nodes, layers), so a
 * replica checks for news with one read (`Store.refresh`) and knows whether its reads of a sync saw one state.
 */
const V3 = `CREATE TABLE IF NOT EXISTS catalog_state (id INTEGER PRIMARY KEY CHECK (id = 1), version BIGINT NOT NULL);
   INSERT INTO catalog_state (id, version) VALUES (1, 0) ON CONFLICT (id) DO NOTHING;`;

/**
 * 5: object prefixes of unpublished versions and layers, deleted once due (gc.ts: a storage-backed store keeps
 * them readable for a grace period). Written by the commit that unpublishes them; never copied to a replica
 * (it stays empty there, as in the embedded catalog, whose files go at the commit).
 */
const V5 = `CREATE TABLE IF NOT EXISTS garbage (prefix TEXT PRIMARY KEY, due_at BIGINT NOT NULL);
   CREATE INDEX IF NOT EXISTS garbage_due ON garbage(due_at);`;

export const CATALOG_MIGRATIONS: Migration[] = [
  { sqlite: V1_SQLITE, postgres: toPostgres(V1_SQLITE) },
  // 2: attribute layers (pipeline results stored against a dataset version's nodes).
  { sqlite: LAYER_MIGRATION, postgres: toPostgres(LAYER_MIGRATION) },
  V3,
  // 4: the host of an ingest job (a shared catalog's job ids carry a pid, which means something on its host only).
  'ALTER TABLE ingest_jobs ADD COLUMN host TEXT',
  V5,
];

/**
 * sqlite's migrations, synchronously (`Store.open` stays synchronous): `user_version` counts the steps done,
 * as `@vantage/sql`'s `migrate` does for sqlite, so either can open the other's files.
 */
export function migrateSqliteCatalog(db: Database.Database): void {
  const version = db.pragma('user_version', { simple: true }) as number;
  for (let v = version; v < CATALOG_MIGRATIONS.length; v++) {
    const step = CATALOG_MIGRATIONS[v];
    db.transaction(() => {
      db.exec(typeof step === 'string' ? step : step.sqlite);
      db.pragma(`user_version = ${v + 1}`);
    })();
  }
}
