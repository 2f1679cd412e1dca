-- Session events across replicas: every change of a session's data (its rev) and its
-- deletion notifies channel `krok_session` with the session's id, in the changing
-- transaction (delivered on commit, not at all on rollback). A trigger, so no writer
-- (uploads, batches, deletes, ones added later) can forget it.
CREATE FUNCTION krok_session_notify() RETURNS trigger AS $$
BEGIN
    PERFORM pg_notify('krok_session', COALESCE(NEW.id, OLD.id));
    RETURN NULL;
END;
$$ LANGUAGE plpgsql;

CREATE TRIGGER sessions_rev_notify AFTER UPDATE OF rev ON sessions
    FOR EACH ROW WHEN (OLD.rev IS DISTINCT FROM NEW.rev) EXECUTE FUNCTION krok_session_notify();

CREATE TRIGGER sessions_delete_notify AFTER DELETE ON sessions
    FOR EACH ROW EXECUTE FUNCTION krok_session_notify();
