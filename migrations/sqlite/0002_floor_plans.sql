-- Floor plans of a tenant's sites (GeoJSON as uploaded) and a session's floor name.

-- `bbox_*` are the plan's coordinate extent (whatever units it is in); `width_m`/`height_m`,
-- when given, are the metric size of that extent (MSFT `floor_info.json`), so a client can
-- draw a lon/lat plan in the metric frame whose origin is the bbox's south-west corner.
CREATE TABLE floor_plans (
    tenant_id   TEXT NOT NULL REFERENCES tenants(id) ON DELETE CASCADE,
    site        TEXT NOT NULL,
    floor       TEXT NOT NULL,
    geojson     TEXT NOT NULL,
    bbox_min_x  REAL NOT NULL,
    bbox_min_y  REAL NOT NULL,
    bbox_max_x  REAL NOT NULL,
    bbox_max_y  REAL NOT NULL,
    width_m     REAL,
    height_m    REAL,
    updated_ms  INTEGER NOT NULL,
    PRIMARY KEY (tenant_id, site, floor)
);

ALTER TABLE sessions ADD COLUMN floor TEXT;
