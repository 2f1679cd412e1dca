-- What the session listing shows of a walk (duration, steps, distance, walker, start time,
-- checkpoint errors), as JSON: stored when the session's default track is computed, with the
-- rev it describes, so a listing is one query and never recomputes tracks.
ALTER TABLE sessions ADD COLUMN summary_json TEXT;
ALTER TABLE sessions ADD COLUMN summary_rev INTEGER;
