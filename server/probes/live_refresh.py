#!/usr/bin/env python3
"""The cost of refreshing a long live session's default track after a few more batches.

    python3 server/probes/live_refresh.py [KROK_BIN] [BATCHES] [MORE] [TRIALS]

defaults: $CARGO_TARGET_DIR/release/krok (or target/release/krok), 3600, 10, 5. Starts its own
`krok serve` on a fresh SQLite file (--no-jobs: no background refresh
runs meanwhile), posts the same BATCHES one-second batches (2 steps, 20 azimuths, 5
pressures, a GNSS fix each) to two sessions, fetches X's default track once (computed whole,
its state kept), then per trial posts MORE batches to both and times `GET /track?format=json`
of X's default track (extended from the new batches) and of Y's `system=a` (the same track
computed whole from every batch, as every refresh did before; on X it would be served from
the row the default wrote), each in wall time and in the server's CPU time (/proc/PID/stat),
and checks that both answers are the same bytes. Standard library only.
"""
import json, os, subprocess, sys, tempfile, time, urllib.request

here = os.path.dirname(os.path.abspath(__file__))
target = os.environ.get("CARGO_TARGET_DIR", os.path.join(here, "..", "..", "target"))
BIN = sys.argv[1] if len(sys.argv) > 1 else os.path.join(target, "release", "krok")
N = int(sys.argv[2]) if len(sys.argv) > 2 else 3600
MORE = int(sys.argv[3]) if len(sys.argv) > 3 else 10
TRIALS = int(sys.argv[4]) if len(sys.argv) > 4 else 5
ADMIN = "krok_probe_admin_key_" + "0" * 44
T0 = 1_700_000_000.0


def batch(i):
    t = T0 + i
    steps = [] if i % 100 >= 97 else [{"t": t + 0.013}, {"t": t + 0.537}]
    az = [{"t": t + k * 0.05 + 0.002, "azimuth_deg": 40.0 + 90.0 * ((i // 60) % 4) + ((i * 20 + k) % 11) * 0.7 - 3.0} for k in range(20)]
    p = [{"t": t + k * 0.2, "hpa": 985.12 - (0.4 if i >= 200 else 0.0) + ((i * 5 + k) % 5) * 0.01} for k in range(5)]
    g = [{"t": t + 0.12, "lat": 49.2 + i * 1e-6, "lon": 16.6 + i * 1e-6, "accuracy_m": 8.0, "provider": "gps"}]
    return {"seq": i + 1, "steps": steps, "azimuth": az, "pressure": p, "gnss": g}


def cpu_s(pid):
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main():
    d = tempfile.mkdtemp()
    env = dict(os.environ, KROK_ADMIN_KEY=ADMIN)
    srv = subprocess.Popen([BIN, "serve", "--addr", "127.0.0.1:0", "--db", f"sqlite://{d}/krok.db", "--no-jobs"],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, env=env, text=True)
    try:
        line = srv.stdout.readline()
        while "listening on" not in line:
            line = srv.stdout.readline()
        url = line.split("listening on ")[1].strip()

        def req(method, path, key, body=None):
            data = json.dumps(body).encode() if body is not None else None
            r = urllib.request.Request(url + path, data=data, method=method, headers={"Authorization": f"Bearer {key}", "content-type": "application/json"})
            with urllib.request.urlopen(r, timeout=600) as resp:
                return resp.read()

        tenant = json.loads(req("POST", "/v1/tenants", ADMIN, {"name": "probe"}))["id"]
        key = json.loads(req("POST", "/v1/keys", ADMIN, {"tenant_id": tenant}))["key"]
        sid, other = (json.loads(req("POST", "/v1/sessions", key, {"device": d, "start_lat": 49.2, "start_lon": 16.6}))["id"] for d in ["x", "y"])
        for i in range(N):
            req("POST", f"/v1/sessions/{sid}/batches", key, batch(i))
            req("POST", f"/v1/sessions/{other}/batches", key, batch(i))
        at = N

        def timed(path):
            c0, w0 = cpu_s(srv.pid), time.perf_counter()
            body = req("GET", path, key)
            return body, time.perf_counter() - w0, cpu_s(srv.pid) - c0

        _, w, c = timed(f"/v1/sessions/{sid}/track?format=json")
        print(f"{N} batches: first default track (whole, state kept) {w * 1e3:.0f} ms wall, {c * 1e3:.0f} ms CPU")
        rows = []
        for trial in range(TRIALS):
            for i in range(at, at + MORE):
                req("POST", f"/v1/sessions/{sid}/batches", key, batch(i))
                req("POST", f"/v1/sessions/{other}/batches", key, batch(i))
            at += MORE
            time.sleep(0.3)
            # Alternating which goes first.
            if trial % 2 == 0:
                a, wa, ca = timed(f"/v1/sessions/{sid}/track?format=json")
                b, wb, cb = timed(f"/v1/sessions/{other}/track?format=json&system=a")
            else:
                b, wb, cb = timed(f"/v1/sessions/{other}/track?format=json&system=a")
                a, wa, ca = timed(f"/v1/sessions/{sid}/track?format=json")
            assert a == b, f"trial {trial}: the extended track differs from the whole one"
            rows.append((wa, ca, wb, cb))
            print(f"+{MORE} batches (now {at}): extended {wa * 1e3:.0f} ms wall {ca * 1e3:.0f} ms CPU; whole {wb * 1e3:.0f} ms wall {cb * 1e3:.0f} ms CPU; same bytes")
        metrics = urllib.request.urlopen(urllib.request.Request(url + "/metrics")).read().decode()
        for name in ["krok_live_tracks_extended_total", "krok_live_tracks_recomputed_total", "krok_live_track_state_bytes"]:
            print(next(l for l in metrics.splitlines() if l.startswith(name + " ")))
        mean = lambda k: sum(r[k] for r in rows) / len(rows) * 1e3
        print(f"mean of {TRIALS}: extended {mean(0):.0f} ms wall / {mean(1):.0f} ms CPU, whole {mean(2):.0f} ms wall / {mean(3):.0f} ms CPU; load average {os.getloadavg()[0]:.1f}")
    finally:
        srv.terminate()
        srv.wait()


if __name__ == "__main__":
    main()
