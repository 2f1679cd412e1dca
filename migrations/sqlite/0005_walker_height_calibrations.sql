-- A walker's height (metres) scales the step-length model; each session with its own truth
-- (checkpoints, good GNSS) records what it said of the walker's step length, and the
-- walker's sessions use the evidence-weighted scale of all of them.
ALTER TABLE walkers ADD COLUMN height_m REAL;

CREATE TABLE walker_calibrations (
    tenant_id        TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    walker_id        TEXT NOT NULL REFERENCES walkers(id) ON DELETE CASCADE,
    session_id       TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    source           TEXT NOT NULL,
    -- True / PDR distance over the session's stretches of known length, the PDR made with
    -- the walker's own profile (step_a, step_b, height_m).
    scale            REAL NOT NULL,
    true_distance_m  REAL NOT NULL,
    created_ms       INTEGER NOT NULL,
    PRIMARY KEY (walker_id, session_id)
);
