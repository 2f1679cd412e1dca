-- API keys may expire (NULL: never), and the keys made at start (from KROK_ADMIN_KEY, or
-- generated at first start) are marked, so a new KROK_ADMIN_KEY retires the previous one
-- while keys made through the API stay until revoked.
ALTER TABLE api_keys ADD COLUMN expires_ms INTEGER;
ALTER TABLE api_keys ADD COLUMN bootstrap INTEGER NOT NULL DEFAULT 0;
UPDATE api_keys SET bootstrap = 1
    WHERE admin = 1 AND label IN ('KROK_ADMIN_KEY', 'generated at first start')
      AND tenant_id IN (SELECT id FROM tenants WHERE name = 'admin');
