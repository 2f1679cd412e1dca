-- A session's start altitude (metres), given with it: with the barometer's change since the
-- start it is the elevation its GPX/GeoJSON exports carry.
ALTER TABLE sessions ADD COLUMN start_alt_m REAL;
