#!/usr/bin/env python3
"""How far the IPIN 2023 walks' GNSS fixes are off, by their claim and their satellites used.

Each fix of the 37 walks (`ipin2023/logs/*.txt`, `ipin2023/more/*.txt.gz` under KROK_DATA_DIR,
default ../shared/data) is compared with the walker's true position at its time: the POSI
checkpoints, interpolated linearly in time (the walkers went straight between them). Fixes
outside the checkpoints' time span are left out, and a fix the log repeats (same position and
claim) counts once. Prints the median error over the claimed 68 % radius per band of claim and
of satellites used, with the number of fixes, and the same per band of satellites alone.

Usage: python3 bench/gnss_cues.py   (standard library only)
"""

from __future__ import annotations

import gzip
import math
import os
import statistics
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("KROK_DATA_DIR", ROOT.parent / "shared" / "data"))
CLAIM_BANDS = [(0.0, 6.0), (6.0, 13.0), (13.0, 1e9)]
SAT_BANDS = [(0, 7), (8, 12), (13, 16), (17, 19), (20, 99)]
MIN_FIXES = 10  # fewer fixes in a cell print as "-"


def lines(path: Path):
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", errors="replace") as f:
        yield from f


def fixes_of(path: Path) -> list[tuple[float, float, int]]:
    """(claim m, error m, satellites used) of every fix within the checkpoints' span."""
    gnss, posi = [], []
    for line in lines(path):
        c = line.strip().split(";")
        # GNSS;AppTimestamp;SensorTimestamp;Lat;Lon;Alt;Bearing;Accuracy;Speed;SatInView;SatInUse
        if c[0] == "GNSS" and len(c) >= 11:
            gnss.append((float(c[1]), float(c[3]), float(c[4]), float(c[7]), int(c[10])))
        # POSI;AppTimestamp;Counter;Lat;Lon;Floor;Building
        elif c[0] == "POSI" and len(c) >= 5:
            posi.append((float(c[1]), float(c[3]), float(c[4])))
    if len(posi) < 2:
        return []
    m_lat = 111_320.0
    m_lon = m_lat * math.cos(math.radians(posi[0][1]))
    out, seen, i = [], set(), 0
    for t, lat, lon, claim, used in sorted(gnss):
        if (lat, lon, claim) in seen or not posi[0][0] <= t <= posi[-1][0] or claim <= 0:
            continue
        seen.add((lat, lon, claim))
        while posi[i + 1][0] < t:
            i += 1
        (t0, la0, lo0), (t1, la1, lo1) = posi[i], posi[i + 1]
        a = (t - t0) / max(t1 - t0, 1e-9)
        err = math.hypot((lat - (la0 + a * (la1 - la0))) * m_lat, (lon - (lo0 + a * (lo1 - lo0))) * m_lon)
        out.append((claim, err, used))
    return out


def main() -> int:
    walks = sorted((DATA / "ipin2023" / "logs").glob("*.txt")) + sorted((DATA / "ipin2023" / "more").glob("*.txt.gz"))
    if not walks:
        print(f"error: no IPIN 2023 walks under {DATA} (set KROK_DATA_DIR)", file=sys.stderr)
        return 1
    fixes = [f for w in walks for f in fixes_of(w)]
    print(f"{len(fixes)} GNSS fixes from {len(walks)} walks\n")
    print("median error / claimed 68 % radius (fixes), by claim and satellites used\n")
    print("| claim | " + " | ".join(f"{a}–{b} used" if b < 99 else f"≥ {a} used" for a, b in SAT_BANDS) + " |")
    print("|---" * (len(SAT_BANDS) + 1) + "|")
    for lo, hi in CLAIM_BANDS:
        cells = []
        for a, b in SAT_BANDS:
            r = [e / c for c, e, u in fixes if lo < c <= hi and a <= u <= b]
            cells.append(f"{statistics.median(r):.2f} ({len(r)})" if len(r) >= MIN_FIXES else "-")
        label = f"≤ {hi:g} m" if lo == 0 else (f"> {lo:g} m" if hi > 1e6 else f"{lo:g}–{hi:g} m")
        print(f"| {label} | " + " | ".join(cells) + " |")
    print("\nby satellites used alone: fixes, median claim, median error, median error / claim\n")
    for a, b in SAT_BANDS:
        s = [(c, e) for c, e, u in fixes if a <= u <= b]
        if s:
            print(f"{a:2d}–{b:2d}: {len(s):5d}  claim {statistics.median(c for c, _ in s):5.1f} m  "
                  f"error {statistics.median(e for _, e in s):5.1f} m  ratio {statistics.median(e / c for c, e in s):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
