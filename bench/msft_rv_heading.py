#!/usr/bin/env python3
"""How far the phone's own heading is off on each MSFT path, segment by segment.

For every pair of consecutive waypoints at least 3 m apart, the circular mean of the Android
rotation vector's azimuth (as `reference_pdr.py` reads it: getOrientation, the device's +Y axis,
as a phone held in front points) over the segment's time, made true with the declination at the
sites (-5.7 deg, Hangzhou, as Krok's --plans-beside-logs takes it), minus the segment's bearing.
The rotation vector is Android's fusion of the same gyro and magnetometer Krok reads, so a
segment off here is off in the field the phone measured, not in Krok's filter. The straight line
between waypoints is only roughly the walked path: a few degrees either way mean nothing.

Usage: bench/.venv/bin/python bench/msft_rv_heading.py [FLOOR ...]   (default F1 F4 F8;
KROK_DATA_DIR as the tests; `bash bench/run.sh` makes the venv)
"""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_pdr as ref  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("KROK_DATA_DIR", ROOT.parent / "shared" / "data"))
DECLINATION_DEG = -5.7
MIN_SEGMENT_M = 3.0


def path_errors(path: Path) -> list[tuple[float, float]]:
    """(heading error in degrees, segment length in metres) per waypoint segment."""
    log = ref.parse_msft(ref.read_bytes(path))
    out = []
    for k in range(len(log.truth_t) - 1):
        de, dn = log.truth_xy[k + 1] - log.truth_xy[k]
        inside = (log.head_t >= log.truth_t[k]) & (log.head_t <= log.truth_t[k + 1])
        if math.hypot(de, dn) < MIN_SEGMENT_M or not inside.any():
            continue
        az = log.azimuth[inside]
        heading = math.degrees(math.atan2(np.sin(az).sum(), np.cos(az).sum())) + DECLINATION_DEG
        bearing = math.degrees(math.atan2(de, dn))
        out.append(((heading - bearing + 180.0) % 360.0 - 180.0, math.hypot(de, dn)))
    return out


def main() -> int:
    floors = sys.argv[1:] or ["F1", "F4", "F8"]
    found = False
    for floor in floors:
        paths = sorted((DATA / "msft-indoor").glob(f"*/{floor}/path_data_files/*.txt"))
        if not paths:
            continue
        found = True
        print(f"## {floor}: rotation-vector heading − segment bearing, deg (segment length)")
        every = []
        for path in paths:
            errs = path_errors(path)
            every += [e for e, _ in errs]
            print(f"{path.name[:10]}  " + "  ".join(f"{e:+.0f} ({d:.0f} m)" for e, d in errs))
        if every:
            print(f"median {np.median(every):+.1f}, median |error| {np.median(np.abs(every)):.1f} over {len(every)} segments\n")
    if not found:
        print(f"error: no MSFT paths under {DATA}/msft-indoor (set KROK_DATA_DIR)", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
