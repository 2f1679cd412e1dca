-- Bytes of live batch JSON each session holds, so a batch past the per-session cap is refused
-- without summing the batches (issue 12: memory bounded by configuration).
ALTER TABLE sessions ADD COLUMN batch_bytes INTEGER NOT NULL DEFAULT 0;
UPDATE sessions SET batch_bytes = (SELECT COALESCE(SUM(LENGTH(CAST(body AS BLOB))), 0) FROM batches WHERE batches.session_id = sessions.id);
