#!/usr/bin/env python3
"""How far the phone's own heading is off on each MSFT path, segment by segment.

For every pair of consecutive waypoints at least 3 m apart, the circular mean of the Android
rotation vector's azimuth (TYPE_ROTATION_VECTOR, Android's getOrientation: the device's +Y axis,
as a phone held in front points) over the segment's time, made true with the declination at the
sites (-5.7 deg, Hangzhou, as Krok's --plans-beside-logs takes it), minus the segment's bearing.
The rotation vector is Android's fusion of the same gyro and magnetometer Krok reads, so a
segment off here is off in the field the phone measured, not in Krok's filter. The straight line
between waypoints is only roughly the walked path: a few degrees either way mean nothing.

Usage: python3 bench/msft_rv_heading.py [FLOOR ...]   (default F1 F4 F8; KROK_DATA_DIR as the tests)
Standard library only.
"""
import glob
import math
import os
import statistics
import sys

DECLINATION_DEG = -5.7
MIN_SEGMENT_M = 3.0


def azimuth(x, y, z):
    """Azimuth (deg, magnetic) of a unit quaternion's rotation, as Android's getOrientation."""
    w = math.sqrt(max(0.0, 1.0 - x * x - y * y - z * z))
    r01 = 2.0 * (x * y - z * w)
    r11 = 1.0 - 2.0 * (x * x + z * z)
    return math.degrees(math.atan2(r01, r11))


def path_errors(path):
    waypoints, rv = [], []
    with open(path, errors="replace") as f:
        for line in f:
            p = line.rstrip("\n").split("\t")
            try:
                if len(p) >= 4 and p[1] == "TYPE_WAYPOINT":
                    waypoints.append((int(p[0]), float(p[2]), float(p[3])))
                elif len(p) >= 5 and p[1] == "TYPE_ROTATION_VECTOR":
                    rv.append((int(p[0]), azimuth(*map(float, p[2:5]))))
            except ValueError:
                continue
    out = []
    for a, b in zip(waypoints, waypoints[1:]):
        de, dn = b[1] - a[1], b[2] - a[2]
        length = math.hypot(de, dn)
        az = [v for t, v in rv if a[0] <= t <= b[0]]
        if length < MIN_SEGMENT_M or not az:
            continue
        s = sum(math.sin(math.radians(v)) for v in az)
        c = sum(math.cos(math.radians(v)) for v in az)
        heading = math.degrees(math.atan2(s, c)) + DECLINATION_DEG
        bearing = math.degrees(math.atan2(de, dn))
        out.append(((heading - bearing + 180.0) % 360.0 - 180.0, length))
    return out


def main():
    root = os.environ.get("KROK_DATA_DIR") or os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "shared", "data")
    floors = sys.argv[1:] or ["F1", "F4", "F8"]
    found = False
    for floor in floors:
        paths = sorted(glob.glob(os.path.join(root, "msft-indoor", "*", floor, "path_data_files", "*.txt")))
        if not paths:
            continue
        found = True
        print(f"## {floor}: rotation-vector heading − segment bearing, deg (segment length)")
        every = []
        for path in paths:
            errs = path_errors(path)
            every += [e for e, _ in errs]
            print(f"{os.path.basename(path)[:10]}  " + "  ".join(f"{e:+.0f} ({d:.0f} m)" for e, d in errs))
        if every:
            print(f"median {statistics.median(every):+.1f}, median |error| {statistics.median(abs(e) for e in every):.1f} over {len(every)} segments\n")
    if not found:
        sys.exit(f"error: no MSFT paths under {root}/msft-indoor (set KROK_DATA_DIR)")


if __name__ == "__main__":
    main()
