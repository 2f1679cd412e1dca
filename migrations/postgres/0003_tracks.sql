-- Tracks as served (issue 13), as migrations/sqlite/0013_tracks.sql (see there for what each
-- column means); flags are booleans, blobs BYTEA.
CREATE TABLE tracks (
    session_id     TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    system         TEXT NOT NULL,
    strategy       TEXT NOT NULL,
    is_default     BOOLEAN NOT NULL,
    options_hash   TEXT NOT NULL,
    rev            BIGINT NOT NULL,
    engine_version TEXT NOT NULL,
    stale          BOOLEAN NOT NULL DEFAULT FALSE,
    computed_ms    BIGINT NOT NULL,
    error          TEXT,
    t_start        DOUBLE PRECISION,
    t_end          DOUBLE PRECISION,
    min_lat        DOUBLE PRECISION,
    min_lon        DOUBLE PRECISION,
    max_lat        DOUBLE PRECISION,
    max_lon        DOUBLE PRECISION,
    n_points       BIGINT NOT NULL DEFAULT 0,
    points_gz      BYTEA,
    output_gz      BYTEA,
    PRIMARY KEY (session_id, system, strategy)
);
CREATE INDEX tracks_default_time ON tracks(strategy, is_default, t_start);
