#!/usr/bin/env python3
"""Hostile-client probes against a real `krok serve` (issue 12): peak memory for one and for
four 10 GB gzip bombs, /healthz latency with 1,100 stalled connections under `ulimit -n 1024`,
another tenant's batch-POST latency during a 250 MB upload, and memory while sessions of
many 1 MB live batches are fetched.

Standard library only. Each probe starts its own server (release build) on a fresh database
in a temporary directory and reads the server's peak RSS (VmHWM) from /proc.

    cargo build --release -p krok
    python3 server/probes/hostile.py            # all probes
    python3 server/probes/hostile.py bombs      # one of: bombs, conns, upload, caches
"""

import http.client
import json
import os
import resource
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import zlib

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
KROK = os.environ.get("KROK_BIN", os.path.join(ROOT, "target", "release", "krok"))
ADMIN = "krok_probe_admin_key_0123456789abcdef0123456789abcdef"


class Server:
    def __init__(self, nofile=None, args=()):
        self.dir = tempfile.TemporaryDirectory(prefix="krok-probe-")
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        self.port = s.getsockname()[1]
        s.close()
        env = dict(os.environ, KROK_ADMIN_KEY=ADMIN, TMPDIR=self.dir.name, RUST_LOG="warn")

        def limit():
            if nofile:
                resource.setrlimit(resource.RLIMIT_NOFILE, (nofile, nofile))

        self.proc = subprocess.Popen(
            [KROK, "serve", "--addr", f"127.0.0.1:{self.port}", "--db", f"sqlite://{self.dir.name}/krok.db", *args],
            env=env, preexec_fn=limit, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(200):
            try:
                if self.get("/healthz")[0] == 200:
                    return
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError("server did not start")

    def request(self, method, path, key=None, body=None, ctype="application/json", timeout=600):
        c = http.client.HTTPConnection("127.0.0.1", self.port, timeout=timeout)
        h = {"content-type": ctype}
        if key:
            h["authorization"] = f"Bearer {key}"
        if isinstance(body, (dict, list)):
            body = json.dumps(body).encode()
        c.request(method, path, body=body, headers=h)
        r = c.getresponse()
        data = r.read()
        c.close()
        return r.status, data

    def get(self, path, key=None):
        return self.request("GET", path, key)

    def tenant(self, name):
        st, t = self.request("POST", "/v1/tenants", ADMIN, {"name": name})
        st, k = self.request("POST", "/v1/keys", ADMIN, {"tenant_id": json.loads(t)["id"]})
        return json.loads(k)["key"]

    def session(self, key, body=None):
        st, s = self.request("POST", "/v1/sessions", key, body or {"device": "probe"})
        return json.loads(s)["id"]

    def peak_rss_mib(self):
        with open(f"/proc/{self.proc.pid}/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
        return float("nan")

    def stop(self):
        self.proc.terminate()
        self.proc.wait(timeout=30)
        self.dir.cleanup()


def bomb_10gb():
    """10 GiB of zeros as concatenated gzip members (a valid gzip file): ~10 MB."""
    path = os.path.join(tempfile.gettempdir(), "krok-probe-bomb-10g.gz")
    if not os.path.exists(path):
        c = zlib.compressobj(9, zlib.DEFLATED, 31)
        chunk = bytes(1 << 20)
        member = b"".join(c.compress(chunk) for _ in range(1024)) + c.flush()
        with open(path, "wb") as f:
            for _ in range(10):
                f.write(member)
    with open(path, "rb") as f:
        return f.read()


def probe_bombs():
    bomb = bomb_10gb()
    out = {}
    for n in (1, 4):
        srv = Server()
        key = srv.tenant("bombs")
        sids = [srv.session(key) for _ in range(n)]
        base = srv.peak_rss_mib()
        results = [None] * n

        def send(i):
            t0 = time.time()
            st, body = srv.request("POST", f"/v1/sessions/{sids[i]}/log", key, bomb, "application/gzip")
            results[i] = (st, time.time() - t0, json.loads(body).get("detail", "")[:90])

        ts = [threading.Thread(target=send, args=(i,)) for i in range(n)]
        [t.start() for t in ts]
        [t.join() for t in ts]
        peak = srv.peak_rss_mib()
        print(f"bombs x{n} ({len(bomb) / 1e6:.1f} MB gzip of 10 GiB): peak RSS {peak:.0f} MiB (idle {base:.0f}); answers {results}")
        out[n] = peak
        srv.stop()
    return out


def probe_conns(count=1100):
    srv = Server(nofile=1024)
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    resource.setrlimit(resource.RLIMIT_NOFILE, (max(soft, min(hard, count + 256)), hard))
    idle = []
    for _ in range(count):
        try:
            s = socket.create_connection(("127.0.0.1", srv.port), timeout=5)
            s.sendall(b"GET /v1/walkers HTTP/1.1\r\nhost: x\r\nx-slow: ")
            idle.append(s)
        except OSError:
            pass
    time.sleep(0.5)
    lat = []
    fails = 0
    for _ in range(20):
        t0 = time.time()
        try:
            st, _ = srv.request("GET", "/healthz", timeout=5)
            ok = st == 200
        except OSError:
            ok = False
        lat.append(time.time() - t0)
        fails += not ok
        time.sleep(0.1)
    print(f"{len(idle)} stalled connections, server ulimit -n 1024: /healthz max {max(lat) * 1000:.0f} ms, median {statistics.median(lat) * 1000:.1f} ms, {fails} of 20 failed")
    for s in idle:
        s.close()
    srv.stop()
    return max(lat), fails


def probe_upload(mb=250):
    srv = Server(args=("--upload-limit-mib", "300"))
    a, b = srv.tenant("uploader"), srv.tenant("phone")
    sid_a = srv.session(a)
    sid_b = srv.session(b, {"device": "phone", "start_lat": 49.2, "start_lon": 16.6})
    # A valid MSFT-layout start (header, 10 s of accelerometer), then garbage lines
    # (random-ish, so gzip does not shrink them).
    t0 = 1574559495401
    head = (f"#\tstartTime:{t0}\n#\tSiteID:probe\tSiteName:probe\tFloorId:f1\tFloorName:F1\n"
            + "".join(f"{t0 + 20 * k}\tTYPE_ACCELEROMETER\t-0.85\t1.82\t9.82\t2\n" for k in range(500))).encode()
    rnd = os.urandom(1 << 20).hex().encode()
    garbage = bytearray()
    while len(garbage) < mb * 1_000_000:
        garbage += rnd[:100] + b"\n" + rnd[len(garbage) % 1000:][:60] + b"\n"
        rnd = rnd[7:] + rnd[:7]
    body = head + bytes(garbage)
    done = threading.Event()
    answer = {}

    def up():
        t0 = time.time()
        answer["status"], data = srv.request("POST", f"/v1/sessions/{sid_a}/log?name=big.csv", a, body, "text/plain")
        answer["secs"] = time.time() - t0
        answer["body"] = data[:160]
        done.set()

    t = threading.Thread(target=up)
    t.start()
    lat = []
    c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=30)
    seq = 0
    t_batch = 1_700_000_000.0
    while not done.is_set():
        seq += 1
        batch = {"seq": seq, "steps": [{"t": t_batch + seq + 0.5}], "azimuth": [{"t": t_batch + seq, "azimuth_deg": 40.0}]}
        t0 = time.time()
        c.request("POST", f"/v1/sessions/{sid_b}/batches", body=json.dumps(batch), headers={"content-type": "application/json", "authorization": f"Bearer {b}"})
        r = c.getresponse()
        r.read()
        lat.append(time.time() - t0)
        time.sleep(0.01)
    t.join()
    lat.sort()
    p99 = lat[int(0.99 * (len(lat) - 1))] if lat else float("nan")
    print(f"{mb} MB upload: {answer.get('status')} in {answer.get('secs', 0):.1f} s ({answer.get('body')!r}); another tenant's {len(lat)} batch POSTs meanwhile: p50 {statistics.median(lat) * 1000:.1f} ms, p99 {p99 * 1000:.1f} ms, max {lat[-1] * 1000:.1f} ms; server peak RSS {srv.peak_rss_mib():.0f} MiB")
    srv.stop()
    return p99


def probe_caches(sessions=3, batches=200, kb=1000):
    """Sessions of many 1 MB live batches (mostly compass readings), each fetched twice:
    memory stays near the cache and parse budgets however much is stored."""
    srv = Server()
    key = srv.tenant("caches")
    h = {"content-type": "application/json", "authorization": f"Bearer {key}"}
    n_az = kb * 1000 // 40
    t0 = 1_700_000_000.0
    for i in range(sessions):
        c = http.client.HTTPConnection("127.0.0.1", srv.port, timeout=120)
        sid = srv.session(key, {"device": "probe", "start_lat": 49.2, "start_lon": 16.6})
        for seq in range(1, batches + 1):
            base = t0 + (seq - 1) * n_az * 0.001
            az = ",".join(f'{{"t":{base + k * 0.001:.3f},"azimuth_deg":40.0}}' for k in range(n_az))
            steps = ",".join(f'{{"t":{base + k * 0.5:.3f}}}' for k in range(1, 40))
            body = f'{{"seq":{seq},"steps":[{steps}],"azimuth":[{az}]}}'
            c.request("POST", f"/v1/sessions/{sid}/batches", body=body, headers=h)
            r = c.getresponse()
            data = r.read()
            if r.status != 200:
                raise RuntimeError(f"batch {seq}: {r.status} {data[:200]}")
        c.close()
        after_posts = srv.peak_rss_mib()
        for _ in range(2):
            t1 = time.time()
            st, data = srv.request("GET", f"/v1/sessions/{sid}/track?format=csv", key)
            what = f"{len(data) / 1e6:.1f} MB" if st == 200 else data[:200]
            print(f"session {i + 1}: {batches} x {kb} kB batches, GET track {st} ({what}) in {time.time() - t1:.1f} s; peak RSS after posts {after_posts:.0f} MiB, now {srv.peak_rss_mib():.0f} MiB")
    srv.stop()


if __name__ == "__main__":
    which = sys.argv[1:] or ["bombs", "conns", "upload", "caches"]
    for w in which:
        {"bombs": probe_bombs, "conns": probe_conns, "upload": probe_upload, "caches": probe_caches}[w]()
