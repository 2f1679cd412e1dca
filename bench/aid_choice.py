#!/usr/bin/env python3
"""Can a walk tell, without its checkpoints, which of its aids to follow?

For each of the 37 IPIN 2023 walks (`ipin2023/logs/*.txt`, `ipin2023/more/*.txt.gz` under
KROK_DATA_DIR, default ../shared/data) a radio map is built from the 36 others (`krok
radiomap build`), and the walk is tracked with `pdr`, `gnss`, `wifi` and `fused` on it (`krok
track`); `krok eval --json` lists its fixes. Scores are the IPIN score (75th percentile of
the horizontal error + 15 m per floor wrong at the checkpoints after the first), as `krok
evaluate` computes it.

Two ideas are measured:
- Which aid holds the dead reckoning's shape: per 60 s window (sliding by 30 s) the PDR track
  at the fixes' times is fitted to an aid's fixes by a rotation and a shift, and the aid with
  the smaller median residual is taken for the better one. Printed: how often that names the
  better of `gnss` and `wifi`, and each aid's RMS error against the checkpoints beside its
  residual about the PDR's shape.
- Combining the tracks instead of the fixes: per checkpoint, the geometric median of the
  `gnss`, `wifi` and `fused` positions, of `pdr`, `gnss` and `wifi`, and the mean of `gnss` and
  `wifi`. Printed: median / mean score and on how many walks each is within 5 % of the best
  single aid.

Usage: python3 bench/aid_choice.py   (standard library only; builds target/release/krok if it
is missing; about 3 minutes on 2 cores)
"""

from __future__ import annotations

import json
import math
import statistics
import sys
from pathlib import Path

from ipin_walks import Track, each_walk, enu, interp, krok, truth_of

STRATEGIES = ["pdr", "gnss", "wifi", "fused"]
WINDOW_S = 60.0


def walk(log: Path, m: Path) -> dict:
    tracks = {s: Track(krok("track", str(log), "--strategy", s, "--radio-map", str(m))) for s in STRATEGIES}
    ev = json.loads(krok("eval", str(log), "--strategy", "fused", "--radio-map", str(m), "--json"))["logs"][0]
    fixes = {
        "gnss": [(f["t"], *enu(f["lat"], f["lon"])) for f in ev["gnss_fixes"] if f["used"]],
        "wifi": [(f["t"], *enu(f["lat"], f["lon"])) for f in ev["wifi_fixes"] if f.get("lat") is not None],
    }
    return {"truth": truth_of(log), "tracks": tracks, "fixes": fixes}


def score(points: list[tuple[float, float, int]], truth: list[tuple[float, float, float, int]]) -> float:
    errs = sorted(math.hypot(p[0] - c[1], p[1] - c[2]) + 15.0 * abs(p[2] - c[3]) for p, c in zip(points[1:], truth[1:]))
    # numpy's default (linear) percentile, as `krok evaluate` reports it
    k = 0.75 * (len(errs) - 1)
    lo = math.floor(k)
    return errs[lo] + (errs[min(lo + 1, len(errs) - 1)] - errs[lo]) * (k - lo)


def geometric_median(pts: list[tuple[float, float]]) -> tuple[float, float]:
    x, y = statistics.median(p[0] for p in pts), statistics.median(p[1] for p in pts)
    for _ in range(50):
        w = [1.0 / max(math.hypot(p[0] - x, p[1] - y), 1e-3) for p in pts]
        x, y = sum(wi * p[0] for wi, p in zip(w, pts)) / sum(w), sum(wi * p[1] for wi, p in zip(w, pts)) / sum(w)
    return x, y


def shape_residual(pdr: Track, fixes: list[tuple[float, float, float]]) -> float | None:
    """Median over windows of the RMS residual after fitting the PDR to the fixes by a rotation
    and a shift (2-D Procrustes)."""
    res = []
    if len(fixes) < 4:
        return None
    t0 = fixes[0][0]
    while t0 < fixes[-1][0]:
        win = [f for f in fixes if t0 <= f[0] < t0 + WINDOW_S]
        t0 += WINDOW_S / 2
        if len(win) < 4:
            continue
        p = [pdr.at(f[0])[:2] for f in win]
        q = [(f[1], f[2]) for f in win]
        pm = (sum(a[0] for a in p) / len(p), sum(a[1] for a in p) / len(p))
        qm = (sum(a[0] for a in q) / len(q), sum(a[1] for a in q) / len(q))
        dot = sum((a[0] - pm[0]) * (b[0] - qm[0]) + (a[1] - pm[1]) * (b[1] - qm[1]) for a, b in zip(p, q))
        cross = sum((a[0] - pm[0]) * (b[1] - qm[1]) - (a[1] - pm[1]) * (b[0] - qm[0]) for a, b in zip(p, q))
        th = math.atan2(cross, dot)
        c, s = math.cos(th), math.sin(th)
        r2 = [
            (qm[0] + c * (a[0] - pm[0]) - s * (a[1] - pm[1]) - b[0]) ** 2 + (qm[1] + s * (a[0] - pm[0]) + c * (a[1] - pm[1]) - b[1]) ** 2 for a, b in zip(p, q)
        ]
        res.append(math.sqrt(sum(r2) / len(r2)))
    return statistics.median(res) if res else None


def fix_rms(fixes: list[tuple[float, float, float]], truth: list[tuple[float, float, float, int]]) -> float | None:
    tt = [c[0] for c in truth]
    inside = [f for f in fixes if tt[0] <= f[0] <= tt[-1]]
    if not inside:
        return None
    d2 = [(f[1] - interp(f[0], tt, [c[1] for c in truth])) ** 2 + (f[2] - interp(f[0], tt, [c[2] for c in truth])) ** 2 for f in inside]
    return math.sqrt(sum(d2) / len(d2))


def main() -> int:
    walks = each_walk(walk)
    if walks is None:
        return 1
    combos = {"median gnss,wifi,fused": ["gnss", "wifi", "fused"], "median pdr,gnss,wifi": ["pdr", "gnss", "wifi"], "mean gnss,wifi": ["gnss", "wifi"]}
    scores: dict[str, list[float]] = {k: [] for k in [*STRATEGIES, *combos]}
    within: dict[str, int] = {k: 0 for k in scores}
    named, named_of = 0, 0
    print(f"{'walk':44s} gnss / wifi score   fixes' RMS error, residual about the PDR's shape (m)")
    for name, w in sorted(walks.items()):
        truth, tracks = w["truth"], w["tracks"]
        sc = {s: score([tracks[s].at(c[0]) for c in truth], truth) for s in STRATEGIES}
        for k, members in combos.items():
            pts = []
            for c in truth:
                ps = [tracks[s].at(c[0]) for s in members]
                xy = geometric_median([p[:2] for p in ps]) if k.startswith("median") else (statistics.fmean(p[0] for p in ps), statistics.fmean(p[1] for p in ps))
                pts.append((*xy, tracks["fused"].at(c[0])[2]))
            sc[k] = score(pts, truth)
        best = min(sc[s] for s in ("pdr", "gnss", "wifi"))
        for k, v in sc.items():
            scores[k].append(v)
            within[k] += v <= 1.05 * best
        shape = {a: shape_residual(tracks["pdr"], w["fixes"][a]) for a in ("gnss", "wifi")}
        rms = {a: fix_rms(w["fixes"][a], truth) for a in ("gnss", "wifi")}
        verdict = ""
        if shape["gnss"] is not None and shape["wifi"] is not None:
            named_of += 1
            right = (shape["gnss"] < shape["wifi"]) == (sc["gnss"] < sc["wifi"])
            named += right
            verdict = "names the better" if right else "names the worse"
        cols = "  ".join(f"{a} {rms[a]:5.2f}, {shape[a]:5.2f}" if rms[a] is not None and shape[a] is not None else f"{a}    -" for a in ("gnss", "wifi"))
        print(f"{name:44s} {sc['gnss']:5.2f} / {sc['wifi']:5.2f}   {cols}  {verdict}")
    print(f"\nthe PDR's shape names the better of gnss and wifi on {named} of {named_of} walks with both")
    print(f"\n{'':24s} median  mean  within 5 % of the best aid")
    for k, v in scores.items():
        print(f"{k:24s} {statistics.median(v):5.2f} {statistics.fmean(v):5.2f}  {within[k]} of {len(v)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
