-- WiFi radio maps, one per tenant and site (the engine's RadioMap JSON: fingerprints with
-- position, floor and RSSI per BSSID), uploaded or built from sessions with checkpoints.
CREATE TABLE radio_maps (
    tenant_id     TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    site          TEXT NOT NULL,
    json          TEXT NOT NULL,
    fingerprints  INTEGER NOT NULL,
    updated_ms    INTEGER NOT NULL,
    PRIMARY KEY (tenant_id, site)
);
