-- Claimed jobs are leased to their replica (as SQLite's 0012_evaluation_leases.sql, see
-- there); claim numbers come from a sequence, so claims on several replicas never share one.
ALTER TABLE evaluations ADD COLUMN claimed_by TEXT;
ALTER TABLE evaluations ADD COLUMN lease_until_ms BIGINT;
CREATE INDEX evaluations_lease ON evaluations(status, lease_until_ms);
CREATE SEQUENCE evaluation_claims;
