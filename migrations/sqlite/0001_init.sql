-- Krok server schema. Times are Unix milliseconds; ids are opaque text.

CREATE TABLE tenants (
    id          TEXT PRIMARY KEY,
    name        TEXT NOT NULL UNIQUE,
    created_ms  INTEGER NOT NULL
);

-- API keys: only the SHA-256 of the key is kept.
CREATE TABLE api_keys (
    id          TEXT PRIMARY KEY,
    tenant_id   TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    hash        BLOB NOT NULL UNIQUE,
    admin       INTEGER NOT NULL DEFAULT 0,
    label       TEXT,
    created_ms  INTEGER NOT NULL
);

CREATE TABLE walkers (
    id          TEXT PRIMARY KEY,
    tenant_id   TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    name        TEXT NOT NULL,
    step_a      REAL NOT NULL,
    step_b      REAL NOT NULL,
    created_ms  INTEGER NOT NULL
);
CREATE INDEX walkers_tenant ON walkers(tenant_id);

-- `seq` orders listings and is the pagination cursor; `rev` bumps on every data change so
-- cached tracks know they are stale.
CREATE TABLE sessions (
    seq         INTEGER PRIMARY KEY AUTOINCREMENT,
    id          TEXT NOT NULL UNIQUE,
    tenant_id   TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    walker_id   TEXT REFERENCES walkers(id) ON DELETE SET NULL,
    device      TEXT,
    site        TEXT,
    start_lat   REAL,
    start_lon   REAL,
    created_ms  INTEGER NOT NULL,
    source      TEXT NOT NULL DEFAULT 'none',   -- none | upload | live
    rev         INTEGER NOT NULL DEFAULT 0,
    steps_total INTEGER NOT NULL DEFAULT 0,
    report_json TEXT
);
CREATE INDEX sessions_tenant ON sessions(tenant_id, seq);

-- The uploaded log, gzip-compressed, byte for byte as received.
CREATE TABLE session_logs (
    session_id  TEXT PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    name        TEXT NOT NULL,
    content_type TEXT NOT NULL,
    format      TEXT NOT NULL,          -- as parsed at upload
    size        INTEGER NOT NULL,
    gz          BLOB NOT NULL
);

-- Live batches as received (JSON); (session, seq) makes replays no-ops.
CREATE TABLE batches (
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    seq         INTEGER NOT NULL,
    body        TEXT NOT NULL,
    steps       INTEGER NOT NULL,
    received_ms INTEGER NOT NULL,
    PRIMARY KEY (session_id, seq)
);

-- Push tokens (Sensor Logger, OsmAnd): scoped to pushing into one tenant as one device.
CREATE TABLE push_tokens (
    id          TEXT PRIMARY KEY,
    tenant_id   TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    hash        BLOB NOT NULL UNIQUE,
    device      TEXT NOT NULL,
    walker_id   TEXT REFERENCES walkers(id) ON DELETE SET NULL,
    created_ms  INTEGER NOT NULL,
    revoked     INTEGER NOT NULL DEFAULT 0
);

-- Which Krok session a pushing app's own session id maps to.
CREATE TABLE push_sessions (
    token_id    TEXT NOT NULL REFERENCES push_tokens(id) ON DELETE CASCADE,
    external_id TEXT NOT NULL,
    session_id  TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    PRIMARY KEY (token_id, external_id)
);
