CREATE TABLE users (
     id TEXT PRIMARY KEY,
     username TEXT NOT NULL UNIQUE COLLATE NOCASE,
     display_name TEXT NOT NULL,
     password_hash TEXT NOT NULL,
     role TEXT NOT NULL CHECK (role IN ('user','admin')),
     disabled INTEGER NOT NULL DEFAULT 0,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE TABLE sessions (
     id_hash TEXT PRIMARY KEY,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     csrf_token TEXT NOT NULL,
     created INTEGER NOT NULL,
     expires INTEGER NOT NULL,
     last_seen INTEGER NOT NULL
   );
   CREATE INDEX sessions_user ON sessions(user_id);
   CREATE TABLE api_tokens (
     id TEXT PRIMARY KEY,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     name TEXT NOT NULL,
     token_hash TEXT NOT NULL UNIQUE,
     created TEXT NOT NULL,
     expires INTEGER,
     last_used INTEGER
   );
   CREATE TABLE dataset_acl (
     dataset_id TEXT PRIMARY KEY,
     owner_id TEXT REFERENCES users(id) ON DELETE SET NULL,
     public INTEGER NOT NULL DEFAULT 0,
     updated TEXT NOT NULL
   );
   CREATE TABLE dataset_grants (
     dataset_id TEXT NOT NULL,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     level TEXT NOT NULL CHECK (level IN ('view','edit','admin')),
     granted_by TEXT,
     created TEXT NOT NULL,
     PRIMARY KEY (dataset_id, user_id)
   );
   CREATE TABLE workspaces (
     id TEXT PRIMARY KEY,
     owner_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     name TEXT NOT NULL,
     description TEXT NOT NULL DEFAULT '',
     render_config TEXT NOT NULL DEFAULT '{}',
     version INTEGER NOT NULL DEFAULT 1,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE INDEX workspaces_owner ON workspaces(owner_id);
   CREATE TABLE workspace_datasets (
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     dataset_id TEXT NOT NULL,
     PRIMARY KEY (workspace_id, dataset_id)
   );
   CREATE TABLE workspace_members (
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     user_id TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     level TEXT NOT NULL CHECK (level IN ('view','edit')),
     via_link TEXT,
     created TEXT NOT NULL,
     PRIMARY KEY (workspace_id, user_id)
   );
   CREATE TABLE elements (
     id TEXT PRIMARY KEY,
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     kind TEXT NOT NULL CHECK (kind IN ('annotation','measurement','selection','view')),
     data TEXT NOT NULL,
     version INTEGER NOT NULL DEFAULT 1,
     created_by TEXT,
     updated_by TEXT,
     created TEXT NOT NULL,
     updated TEXT NOT NULL
   );
   CREATE INDEX elements_ws ON elements(workspace_id, kind);
   CREATE TABLE share_links (
     id TEXT PRIMARY KEY,
     workspace_id TEXT NOT NULL REFERENCES workspaces(id) ON DELETE CASCADE,
     token_hash TEXT NOT NULL UNIQUE,
     scope TEXT NOT NULL CHECK (scope IN ('view','edit')),
     created_by TEXT NOT NULL REFERENCES users(id) ON DELETE CASCADE,
     created TEXT NOT NULL,
     expires INTEGER,
     revoked INTEGER NOT NULL DEFAULT 0
   );
   CREATE TABLE changes (
     seq INTEGER PRIMARY KEY AUTOINCREMENT,
     workspace_id TEXT NOT NULL,
     event TEXT NOT NULL,
     created INTEGER NOT NULL
   );
   CREATE INDEX changes_ws ON changes(workspace_id, seq);