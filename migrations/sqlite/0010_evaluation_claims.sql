-- Fair evaluation scheduling: each claim takes the next number, so the tenant served least
-- recently can go first. An evaluation's status may now also be `cancelled`.
ALTER TABLE evaluations ADD COLUMN claim_seq INTEGER;
CREATE INDEX evaluations_tenant_status ON evaluations(tenant_id, status);
