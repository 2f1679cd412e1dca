#!/usr/bin/env python3
"""Do the IPIN 2023 walks' WiFi fixes err the same way where other walks' fixes erred?

For each of the 37 walks (`ipin2023/logs/*.txt`, `ipin2023/more/*.txt.gz` under KROK_DATA_DIR,
default ../shared/data) a radio map is built from the 36 others (`krok radiomap build`), and
the walk is corrected with `fused` on it (`krok eval --json`, which lists every WiFi fix, and
`krok track` for the fused track). Each fix's error is its position minus the walker's true
position at its time (the POSI checkpoints, interpolated linearly in time; fixes outside their
span are left out).

A fix is then corrected by the other walks' fixes near the same place on the same floor
(within RADIUS_M): their mean error, shrunk towards zero by its own uncertainty (positive-part
James-Stein: mean x max(0, 1 - var/n / |mean|^2)), and subtracted. "Near" is taken three
ways: at the walker's true position (an oracle: says whether the map's error has a place at
all), at the fused track's position (what a filter could look up), and at the fix's own
position (there the other walks' fixes are looked up by theirs as well; in the other two by
where their walkers truly were, as a map's walks are placed by their checkpoints). Prints each walk's RMS error before and after, and the RMS over all walks.

Usage: python3 bench/wifi_bias_field.py   (standard library only; builds target/release/krok
if it is missing; about 4 minutes on 2 cores)
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from ipin_walks import Track, each_walk, enu, interp, krok, truth_of

RADIUS_M = 5.0


def walk(log: Path, m: Path) -> list[dict]:
    """The walk's WiFi fixes with their errors and the three places to look them up at."""
    fixes = json.loads(krok("eval", str(log), "--strategy", "fused", "--radio-map", str(m), "--json"))["logs"][0]["wifi_fixes"]
    track = Track(krok("track", str(log), "--strategy", "fused", "--radio-map", str(m)))
    posi = truth_of(log)
    pt, pe, pn, pfl = [p[0] for p in posi], [p[1] for p in posi], [p[2] for p in posi], [float(p[3]) for p in posi]
    out = []
    for f in fixes:
        t = f["t"]
        if f.get("lat") is None or not pt[0] <= t <= pt[-1]:
            continue
        true = (interp(t, pt, pe), interp(t, pt, pn))
        fix = enu(f["lat"], f["lon"])
        fused = track.at(t)[:2]
        out.append({"true": true, "fix": fix, "fused": fused, "floor": round(interp(t, pt, pfl)), "err": (fix[0] - true[0], fix[1] - true[1])})
    return out


def shrunk_mean(errs: list[tuple[float, float]]) -> tuple[float, float]:
    n = len(errs)
    me, mn = sum(e[0] for e in errs) / n, sum(e[1] for e in errs) / n
    var = sum((e[0] - me) ** 2 + (e[1] - mn) ** 2 for e in errs) / n / n
    k = max(0.0, 1.0 - var / (me * me + mn * mn + 1e-9))
    return me * k, mn * k


def main() -> int:
    fixes = each_walk(walk)
    if fixes is None:
        return 1
    totals = {k: [0.0, 0] for k in ("before", "true", "fused", "fix")}
    print(f"{'walk':44s} {'fixes':>5s}  RMS error (m): before, corrected at the true / fused / fix position")
    for name, own in sorted(fixes.items()):
        others = [f for n, fs in fixes.items() if n != name for f in fs]
        sums = {k: 0.0 for k in totals}
        for f in own:
            sums["before"] += f["err"][0] ** 2 + f["err"][1] ** 2
            for at in ("true", "fused", "fix"):
                x, y = f[at]
                # The other walks' fixes sit where their walkers truly were (a map's walks are
                # placed by their checkpoints), except in the look-up by the fix's own position.
                them = "fix" if at == "fix" else "true"
                near = [o["err"] for o in others if o["floor"] == f["floor"] and math.hypot(o[them][0] - x, o[them][1] - y) < RADIUS_M]
                be, bn = shrunk_mean(near) if len(near) >= 3 else (0.0, 0.0)
                sums[at] += (f["err"][0] - be) ** 2 + (f["err"][1] - bn) ** 2
        if not own:
            continue
        for k, v in sums.items():
            totals[k][0] += v
            totals[k][1] += len(own)
        rms = {k: math.sqrt(v / len(own)) for k, v in sums.items()}
        print(f"{name:44s} {len(own):5d}  {rms['before']:5.2f}  {rms['true']:5.2f} / {rms['fused']:5.2f} / {rms['fix']:5.2f}")
    rms = {k: math.sqrt(v / n) for k, (v, n) in totals.items()}
    print(f"{'all walks':44s} {totals['before'][1]:5d}  {rms['before']:5.2f}  {rms['true']:5.2f} / {rms['fused']:5.2f} / {rms['fix']:5.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
