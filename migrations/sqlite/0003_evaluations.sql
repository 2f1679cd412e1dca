-- Batch evaluations (sessions × strategies × systems) run as background jobs. A job left
-- `running` by a crash is queued again at start.
CREATE TABLE evaluations (
    id            TEXT PRIMARY KEY,
    tenant_id     TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    status        TEXT NOT NULL,            -- queued | running | done | failed
    request_json  TEXT NOT NULL,
    done          INTEGER NOT NULL DEFAULT 0,
    total         INTEGER NOT NULL,
    result_json   TEXT,
    error         TEXT,
    created_ms    INTEGER NOT NULL,
    updated_ms    INTEGER NOT NULL
);
CREATE INDEX evaluations_tenant ON evaluations(tenant_id, created_ms);
CREATE INDEX evaluations_status ON evaluations(status, created_ms);
