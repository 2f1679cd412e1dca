-- Several replicas may share one database (PostgreSQL; SQLite keeps the same schema): a
-- claimed job is leased to its replica, which renews the lease while it runs. A job whose
-- lease ran out (its replica crashed) is claimable again; at start only those are requeued,
-- never the jobs other replicas are running. `claim_seq` identifies the claim, so a replica
-- that lost its lease cannot write over the new one. Jobs running before this migration have
-- no lease and count as expired.
ALTER TABLE evaluations ADD COLUMN claimed_by TEXT;
ALTER TABLE evaluations ADD COLUMN lease_until_ms INTEGER;
CREATE INDEX evaluations_lease ON evaluations(status, lease_until_ms);
