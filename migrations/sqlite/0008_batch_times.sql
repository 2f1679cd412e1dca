-- Each live batch's earliest and latest record time (session clock, seconds), and the
-- session's over all its batches: a batch that would stretch its session over the maximum
-- span is refused at once, and deleting a batch recomputes the session's range from the
-- rest. NULL: no timed record (or a batch stored before this migration).
ALTER TABLE batches ADD COLUMN t_min REAL;
ALTER TABLE batches ADD COLUMN t_max REAL;
ALTER TABLE sessions ADD COLUMN t_min REAL;
ALTER TABLE sessions ADD COLUMN t_max REAL;
