-- Tracks as served (issue 13): one row per session, system and strategy, with what it was
-- made from (the session's rev, the engine version, a hash of the options the session's
-- walker and start gave) so a row is served only while all three still hold; `stale` marks
-- rows an aid changed under (a site's radio map or floor plan). `output_gz` is the whole
-- served track and report (gzip JSON); `points_gz` the points with Unix time and lat/lon for
-- queries across sessions, bounded by the time and bbox columns (NULL: no UTC clock / no
-- geodetic anchor). A row with `error` says the session made no track at `rev` (so the
-- background refresh does not retry it until new data comes).
CREATE TABLE tracks (
    session_id     TEXT NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    system         TEXT NOT NULL,          -- a | b; '' on an error row of the default
    strategy       TEXT NOT NULL,
    is_default     INTEGER NOT NULL,       -- the system the session gets when none is asked
    options_hash   TEXT NOT NULL,
    rev            INTEGER NOT NULL,
    engine_version TEXT NOT NULL,
    stale          INTEGER NOT NULL DEFAULT 0,
    computed_ms    INTEGER NOT NULL,
    error          TEXT,
    t_start        REAL,
    t_end          REAL,
    min_lat        REAL,
    min_lon        REAL,
    max_lat        REAL,
    max_lon        REAL,
    n_points       INTEGER NOT NULL DEFAULT 0,
    points_gz      BLOB,
    output_gz      BLOB,
    PRIMARY KEY (session_id, system, strategy)
);
CREATE INDEX tracks_default_time ON tracks(strategy, is_default, t_start);
