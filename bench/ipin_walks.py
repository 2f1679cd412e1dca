"""What aid_choice.py and wifi_bias_field.py share: the 37 IPIN 2023 walks under KROK_DATA_DIR,
their POSI truth and `krok track`'s tracks in one local frame, and each walk run against a
radio map of the others."""

from __future__ import annotations

import bisect
import csv
import gzip
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

ROOT = Path(__file__).resolve().parent.parent
DATA = Path(os.environ.get("KROK_DATA_DIR", ROOT.parent / "shared" / "data"))
KROK = ROOT / "target" / "release" / "krok"
EARTH_M = 6378137.0
LAT0, LON0 = 49.4613, 11.1115  # one local frame for both IPIN sites (a few hundred metres apart)


def enu(lat: float, lon: float) -> tuple[float, float]:
    return (math.radians(lon - LON0) * EARTH_M * math.cos(math.radians(LAT0)), math.radians(lat - LAT0) * EARTH_M)


def interp(t: float, ts: list[float], vs: list[float]) -> float:
    i = bisect.bisect_left(ts, t)
    if i <= 0:
        return vs[0]
    if i >= len(ts):
        return vs[-1]
    w = (t - ts[i - 1]) / (ts[i] - ts[i - 1]) if ts[i] > ts[i - 1] else 0.0
    return vs[i - 1] + w * (vs[i] - vs[i - 1])


def truth_of(path: Path) -> list[tuple[float, float, float, int]]:
    """POSI checkpoints: (t, east m, north m, floor)."""
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", errors="replace") as f:
        rows = [line.strip().split(";") for line in f if line.startswith("POSI;")]
    return [(float(c[1]), *enu(float(c[3]), float(c[4])), int(float(c[5]))) for c in rows]


class Track:
    """A `krok track` CSV, in the local frame, to read at any time."""

    def __init__(self, text: str):
        rows = list(csv.DictReader(text.splitlines()))
        self.t = [float(r["t"]) for r in rows]
        pos = [enu(float(r["lat"]), float(r["lon"])) for r in rows]
        self.e, self.n = [p[0] for p in pos], [p[1] for p in pos]
        self.floor = [float(r["floor"] or 0) for r in rows]

    def at(self, t: float) -> tuple[float, float, int]:
        return interp(t, self.t, self.e), interp(t, self.t, self.n), round(interp(t, self.t, self.floor))


def krok(*args: str) -> str:
    return subprocess.run([str(KROK), *args], check=True, capture_output=True, text=True).stdout


def each_walk(run: Callable[[Path, Path], object]) -> dict[str, object] | None:
    """`run(log, map)` for every walk, `map` a radio map of the 36 others, one walk per core;
    `None` (and a line on stderr) without the data."""
    logs = sorted((DATA / "ipin2023" / "logs").glob("*.txt")) + sorted((DATA / "ipin2023" / "more").glob("*.txt.gz"))
    if not logs:
        print(f"no IPIN logs under {DATA} (set KROK_DATA_DIR)", file=sys.stderr)
        return None
    if not KROK.exists():
        subprocess.run(["cargo", "build", "--release", "--locked", "--workspace", "--bin", "krok"], cwd=ROOT, check=True)
    with tempfile.TemporaryDirectory() as d:

        def one(log: Path) -> object:
            m = Path(d) / f"{log.name.split('.')[0]}.map.json"
            krok("radiomap", "build", "--out", str(m), *(str(o) for o in logs if o != log))
            return run(log, m)

        with ThreadPoolExecutor(max_workers=os.cpu_count() or 2) as pool:
            return dict(zip((log.name.split(".")[0] for log in logs), pool.map(one, logs)))
