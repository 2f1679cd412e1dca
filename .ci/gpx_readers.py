#!/usr/bin/env python3
"""Read every GPX and GeoJSON file Krok wrote (listed in DIR/manifest.jsonl) with independent
readers: gpxpy for GPX, Python's geojson plus RFC 7946 checks for GeoJSON. Each manifest line
names the files and what they must hold: the number of points and the first point's UTC time
(Unix seconds; null for a log with no way to UTC). Lines without `first_utc` but with an
`ipin_log` get it here, from the log's own text: its first POSI line's AppTimestamp plus the
median of its GNSS lines' UTC - AppTimestamp.

Usage: gpx_readers.py DIR   (exits non-zero naming every failed check)
"""
import datetime as dt
import gzip
import json
import math
import statistics
import sys
from pathlib import Path

import geojson
import gpxpy

TOL_S = 1.5e-3  # times are written to the millisecond
KROK_NS = "https://krok.dev/gpx/1"


def ipin_first_utc(path):
    raw = Path(path).read_bytes()
    text = (gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw).decode()
    offsets, posi = [], None
    for line in text.splitlines():
        f = line.split(";")
        if f[0] == "GNSS":
            offsets.append(float(f[2]) - float(f[1]))
        elif f[0] == "POSI" and posi is None:
            posi = float(f[1])
    offsets.sort()
    return posi + offsets[len(offsets) // 2]


def unix(t):
    if t.tzinfo is None:
        t = t.replace(tzinfo=dt.timezone.utc)
    return t.timestamp()


def parse_iso(s):
    return unix(dt.datetime.fromisoformat(s.replace("Z", "+00:00")))


def check_gpx(path, want_points, first_utc, fail):
    g = gpxpy.parse(path.read_text())
    pts = [p for t in g.tracks for s in t.segments for p in s.points]
    if len(pts) != want_points:
        fail(f"{len(pts)} points, expected {want_points}")
    if first_utc is None:
        if any(p.time for p in pts):
            fail("a log without UTC got <time>")
        rel = [e for p in pts for e in p.extensions if e.tag == f"{{{KROK_NS}}}relative_time_s"]
        if len(rel) != len(pts):
            fail(f"{len(rel)} krok:relative_time_s for {len(pts)} points")
    else:
        if not all(p.time for p in pts):
            fail("a point without <time>")
            return
        ts = [unix(p.time) for p in pts]
        if any(b <= a for a, b in zip(ts, ts[1:])):
            fail("times not strictly increasing")
        if abs(ts[0] - first_utc) > TOL_S:
            fail(f"first time {pts[0].time.isoformat()} ({ts[0]:.3f}) != the log's first point {first_utc:.3f}")
    ele = [p.elevation is not None for p in pts]
    if any(ele) and not all(ele):
        fail("some points lack <ele>")
    return len(pts)


def check_geojson(path, want_points, first_utc, fail):
    obj = geojson.loads(path.read_text())
    if not obj.is_valid:
        fail(f"geojson: {obj.errors()}")
    raw = json.loads(path.read_text())
    if raw.get("type") != "FeatureCollection":
        fail("not a FeatureCollection")
    if "crs" in raw:
        fail("RFC 7946 has no crs member")
    feats = raw["features"]
    lines = [f for f in feats if f["geometry"]["type"] == "LineString"]
    if len(lines) != 1:
        fail(f"{len(lines)} LineStrings")
        return
    line = lines[0]
    coords = line["geometry"]["coordinates"]
    if len(coords) != want_points:
        fail(f"{len(coords)} coordinates, expected {want_points}")
    for c in coords:
        if len(c) not in (2, 3) or not (-180 <= c[0] <= 180 and -90 <= c[1] <= 90) or not all(map(math.isfinite, c)):
            fail(f"position {c} is not lon, lat[, ele] (RFC 7946 3.1.1)")
            break
    points = [f for f in feats if f["geometry"]["type"] == "Point"]
    if len(points) != want_points:
        fail(f"{len(points)} Point features, expected {want_points}")
    props = line["properties"]
    if first_utc is None:
        if "coordTimes" in props or any("time" in p["properties"] for p in points):
            fail("a log without UTC got times")
        if len(props.get("relative_times_s", [])) != len(coords):
            fail("relative_times_s not aligned with the coordinates")
        return
    ct = [parse_iso(t) for t in props.get("coordTimes", [])]
    if len(ct) != len(coords):
        fail(f"{len(ct)} coordTimes for {len(coords)} coordinates")
        return
    if any(b <= a for a, b in zip(ct, ct[1:])):
        fail("coordTimes not strictly increasing")
    if abs(ct[0] - first_utc) > TOL_S:
        fail(f"first coordTime {props['coordTimes'][0]} != {first_utc:.3f}")
    if parse_iso(props["start_time"]) != ct[0] or parse_iso(props["end_time"]) != ct[-1]:
        fail("start_time/end_time differ from coordTimes' ends")
    if [parse_iso(p["properties"]["time"]) for p in points] != ct:
        fail("the Points' times differ from coordTimes")


def main():
    d = Path(sys.argv[1])
    failures, n = [], 0
    for line in (d / "manifest.jsonl").read_text().splitlines():
        m = json.loads(line)
        first = m.get("first_utc")
        if first is None and m.get("ipin_log"):
            first = ipin_first_utc(m["ipin_log"])
        for ext, check in (("gpx", check_gpx), ("geojson", check_geojson)):
            name = f"{m['name']}.{ext}"
            errs = []
            check(d / name, m["points"], first, errs.append)
            n += 1
            status = "ok" if not errs else "FAILED: " + "; ".join(errs)
            print(f"{name:48} {m['points']:5} points  {m.get('writer', '')}: {status}")
            failures += [f"{name}: {e}" for e in errs]
    if n == 0:
        failures.append("no files to read")
    if failures:
        print("\n".join(failures), file=sys.stderr)
        sys.exit(1)
    print(f"{n} files read by gpxpy {gpxpy.__version__} and geojson {geojson.__version__}: all ok")


if __name__ == "__main__":
    main()
