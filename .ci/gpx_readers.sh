#!/usr/bin/env bash
# Independent readers of Krok's exports: gpxpy and Python's geojson (PyPI, in a venv) read
# every GPX and GeoJSON written for each log format (engine/tests/export_readers.rs writes
# them with KROK_EXPORT_DIR set), an IPIN log through `krok track`, and a live session that
# `krok-client replay` streams from the same IPIN log into `krok serve`, fetched back with
# `krok-client track`. .ci/gpx_readers.py checks point counts, strictly increasing times and
# the first time against the log's own UTC.
# Usage: bash .ci/gpx_readers.sh   (VENV, PORT, KROK_DATA_DIR may be set)
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-target/gpx-readers-venv}
PORT=${PORT:-18778}
DATA=${KROK_DATA_DIR:-../shared/data}
KEY=krok_gpx_readers_admin_00000000000000000000000000000000000000000
IPIN_LOG=ipin2023/logs/IPIN2023_T3_TrainingTrial01_repetition01.txt

if ! "$VENV/bin/python" -c 'import gpxpy, geojson' 2>/dev/null; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q gpxpy geojson
fi

OUT=$(mktemp -d)
PID=
cleanup() { [ -n "$PID" ] && { kill "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; }; rm -rf "$OUT"; }
trap cleanup EXIT

# Every log format the data directory has, plus the simulator (the test skips real logs
# without the data directory, and fails under CI=true).
KROK_EXPORT_DIR="$OUT" cargo test -q --locked --workspace --test export_readers

if [ -d "$DATA" ]; then
    IPIN="$DATA/$IPIN_LOG"
    [ -f "$IPIN" ] || IPIN="$IPIN.gz"
    cargo build -q --locked --workspace --bin krok --bin krok-client
    # The CLI's export of an uploaded-style IPIN log.
    ./target/debug/krok track "$IPIN" --output gpx --out "$OUT/cli_ipin.gpx"
    ./target/debug/krok track "$IPIN" --output geojson --out "$OUT/cli_ipin.geojson"
    N=$(( $(./target/debug/krok track "$IPIN" --output csv | wc -l) - 1 ))
    echo "{\"name\": \"cli_ipin\", \"points\": $N, \"ipin_log\": \"$IPIN\", \"writer\": \"krok track\"}" >>"$OUT/manifest.jsonl"

    # A live session replayed from it.
    export KROK_ADMIN_KEY=$KEY KROK_SERVER="http://127.0.0.1:$PORT" KROK_API_KEY=$KEY
    ./target/debug/krok serve --addr "127.0.0.1:$PORT" --db "sqlite://$OUT/krok.db" >"$OUT/server.log" 2>&1 &
    PID=$!
    for _ in $(seq 100); do curl -sf "$KROK_SERVER/healthz" >/dev/null && break; sleep 0.2; done
    SID=$(./target/debug/krok-client replay "$IPIN" --speed 0 --batch-seconds 2 --state "$OUT/replay.json" 2>/dev/null)
    ./target/debug/krok-client track "$SID" --format gpx --out "$OUT/live_ipin.gpx"
    ./target/debug/krok-client track "$SID" --format geojson --out "$OUT/live_ipin.geojson"
    N=$(./target/debug/krok-client track "$SID" --format json | python3 -c 'import json,sys; print(len(json.load(sys.stdin)["track"]["points"]))')
    echo "{\"name\": \"live_ipin\", \"points\": $N, \"ipin_log\": \"$IPIN\", \"writer\": \"krok-client track (live session)\"}" >>"$OUT/manifest.jsonl"
elif [ "${CI:-}" = "true" ]; then
    echo "gpx_readers: no data directory $DATA; CI=true requires it" >&2
    exit 1
else
    echo "gpx_readers: no data directory $DATA (set KROK_DATA_DIR): CLI and live checks skipped" >&2
fi

"$VENV/bin/python" .ci/gpx_readers.py "$OUT"
