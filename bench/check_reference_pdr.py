#!/usr/bin/env python3
"""Checks that bench/reference_pdr.py computes what the competition's algorithm computes.

The vectorised step detector and stride model are compared with a plain per-sample loop
(written out the way the algorithm is described, one sample at a time, as the original does) on
every vendored log; the heading and map conventions are checked against cases whose answer is
known. Usage: python3 bench/check_reference_pdr.py   (exit status 1 on any failure)
"""

from __future__ import annotations

import math
import os
import sys
from collections import deque

from pathlib import Path

import numpy as np
from scipy import signal

sys.path.insert(0, str(Path(__file__).resolve().parent))
import reference_pdr as ref  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
FAILURES: list[str] = []


def check(ok: bool, what: str) -> None:
    print(("ok   " if ok else "FAIL ") + what)
    if not ok:
        FAILURES.append(what)


def steps_one_sample_at_a_time(t_ms, acc):
    """The detector as a streaming loop: filter, window, classify, pair peaks with valleys."""
    b, a = signal.butter(4, 2.0 / 25.0, "low")
    z = signal.lfilter_zi(b, a)
    for _ in range(2):
        _, z = signal.lfilter(b, a, np.full(22, 9.81), zi=z)
    window = deque([0.0] * 22, maxlen=22)
    last_class, last_detrended = 0, 0.0
    have = 0  # 0 nothing, 1 peak seen, 2 step counted
    peak = [0.0, 0.0]
    valley = [-math.inf, 0.0]  # no valley yet
    found = []
    for t, (x, y, zz) in zip(t_ms.tolist(), acc.tolist()):
        out, z = signal.lfilter(b, a, [math.sqrt(x * x + y * y + zz * zz)], zi=z)
        f = float(out[0])
        window.append(f)
        w = np.array(window)
        mean, sd = w.mean(), w.std()
        thr = max(0.6, 0.4 * sd)
        d = f - mean
        cls = 1 if d > max(last_detrended, thr) else (-1 if d < min(last_detrended, -thr) else 0)
        if cls == 0 and last_class == 1:  # a peak just ended
            if have == 0:
                peak, have = [t, f], 1
            elif have == 1 and t - peak[0] <= 250 and f > peak[1]:
                peak = [t, f]
            elif have == 2 and t - peak[0] > 250:
                peak, have = [t, f], 1
        if cls == 0 and last_class == -1:  # a valley just ended
            if have == 1 and t - valley[0] > 250:
                valley, have = [t, f], 2
                found.append((t, peak[1], valley[1], sd * sd))
            elif have == 2 and t - valley[0] <= 250 and f < valley[1]:
                valley = [t, f]
        last_class, last_detrended = cls, d
    return found


def strides_one_at_a_time(found):
    out = []
    periods = deque(maxlen=2)
    for i, (t, hi, lo, _var) in enumerate(found):
        if i == 0:
            k = 0.4
        else:
            periods.append((t - found[i - 1][0]) / 1000.0)
            mean_period = sum(periods) / len(periods)
            k = 0.21468084 + 0.09154517 / mean_period + 0.02301998 * found[i - 1][3]
            k = min(max(k, 0.4), 0.8)
        out.append(max(hi - lo, 1.0) ** 0.25 * k)
    return out


def main() -> int:
    data = Path(os.environ.get("KROK_DATA_DIR") or ROOT.parent / "shared" / "data")
    logs = sorted(p for p in (data / "msft-indoor").glob("*/*/path_data_files/*") if p.name.endswith((".txt", ".txt.gz")))
    ipin = sorted(p for p in (data / "ipin2023/logs").glob("*") if p.name.endswith((".txt", ".txt.gz")))
    check(len(logs) == 27 and len(ipin) == 5, f"found the real logs in {data} ({len(logs)} MSFT, {len(ipin)} IPIN; set KROK_DATA_DIR)")

    for path in logs + ipin:
        data = ref.read_bytes(path)
        log = ref.parse_msft(data) if path in logs else ref.parse_ipin(data)
        loop = steps_one_sample_at_a_time(log.acc_t, log.acc)
        vec = ref.detect_steps(log.acc_t, log.acc)
        same_t = len(loop) == len(vec.t) and all(a[0] == b for a, b in zip(loop, vec.t))
        close = same_t and np.allclose(np.array([s[1:] for s in loop]).reshape(-1, 3),
                                       np.column_stack([vec.acc_max, vec.acc_min, vec.acc_var]),
                                       rtol=0, atol=1e-9)
        strides = same_t and np.allclose(strides_one_at_a_time(loop), ref.stride_lengths(vec),
                                         rtol=0, atol=1e-9)
        check(same_t and close and strides,
              f"{path.name}: {len(vec.t)} steps and strides equal the per-sample loop's")

    # Heading convention: a phone lying flat, rotated by +30 deg about z (counter-clockwise seen
    # from above) points its top edge 30 deg west of north: azimuth -30 deg; a step then goes
    # (-sin 30, cos 30) in (east, north).
    half = math.radians(30) / 2
    az = ref.azimuth_from_rotation_vector(np.array([[0.0, 0.0, math.sin(half)]]))[0]
    check(abs(math.degrees(az) + 30) < 1e-9, f"rotation about +z by 30 deg -> azimuth {math.degrees(az):.6f} deg")
    az = ref.azimuth_from_rotation_vector(np.array([[0.0, 0.0, 1.0]]))[0]  # 180 deg
    check(abs(abs(math.degrees(az)) - 180) < 1e-9, "rotation by 180 deg -> azimuth +-180 deg")

    # IPIN's AHRS carries both yaw (= -azimuth) and the rotation vector: they must agree.
    for path in ipin:
        data = ref.read_bytes(path)
        rv, yaw = ref.parse_ipin(data, "rv").azimuth, ref.parse_ipin(data, "yaw").azimuth
        diff = np.degrees(np.abs(np.angle(np.exp(1j * (rv - yaw)))))
        check(diff.max() < 0.5, f"{path.name}: rotation-vector azimuth vs -yaw, max {diff.max():.3f} deg")

    # Local metres: near 49.46 N 0.001 deg of latitude is 111.22 m, of longitude
    # 72.50 m (WGS84 meridian and prime-vertical radii).
    xy = ref.latlon_to_local(np.array([49.46, 49.461, 49.46]), np.array([11.11, 11.11, 11.111]))
    check(abs(xy[1, 1] - 111.22) < 0.02 and abs(xy[1, 0]) < 1e-9, f"0.001 deg north -> {xy[1, 1]:.3f} m")
    check(abs(xy[2, 0] - 72.50) < 0.02 and abs(xy[2, 1]) < 1e-9, f"0.001 deg east -> {xy[2, 0]:.3f} m")

    print(f"{len(FAILURES)} failure(s)")
    return 1 if FAILURES else 0


if __name__ == "__main__":
    sys.exit(main())
