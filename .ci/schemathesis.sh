#!/usr/bin/env bash
# Property-based API test: schemathesis against the committed openapi/openapi.json, on a
# fresh `krok serve` with a temp database. Fails on any 5xx or a response that breaks the
# spec. Usage: bash .ci/schemathesis.sh   (MAX_EXAMPLES, VENV, PORT may be set)
set -euo pipefail
cd "$(dirname "$0")/.."

VENV=${VENV:-target/schemathesis-venv}
PORT=${PORT:-18777}
MAX_EXAMPLES=${MAX_EXAMPLES:-25}
KEY=krok_schemathesis_admin_0000000000000000000000000000000000000000
export KROK_ADMIN_KEY=$KEY

if [ ! -x "$VENV/bin/schemathesis" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install -q schemathesis
fi

cargo build -q --locked --workspace --bin krok
TMP=$(mktemp -d)
# The fuzzer sends thousands of requests with bad keys from one address: with the failed-auth
# limit on, most would be answered 429 and the 401 checks would see no 401 (the limit itself
# is tested in server/tests/keys.rs).
./target/debug/krok serve --addr "127.0.0.1:$PORT" --db "sqlite://$TMP/krok.db" --auth-fail-burst 0 >"$TMP/server.log" 2>&1 &
PID=$!
cleanup() { kill "$PID" 2>/dev/null || true; wait "$PID" 2>/dev/null || true; rm -rf "$TMP"; }
trap cleanup EXIT
for _ in $(seq 50); do curl -sf "http://127.0.0.1:$PORT/healthz" >/dev/null && break; sleep 0.2; done

# Some resources to find: a walker and a live session with one batch.
BASE="http://127.0.0.1:$PORT"
H="Authorization: Bearer $KEY"
curl -sf -X POST "$BASE/v1/walkers" -H "$H" -H 'content-type: application/json' -d '{"name":"st"}' >/dev/null
SID=$(curl -sf -X POST "$BASE/v1/sessions" -H "$H" -H 'content-type: application/json' -d '{"device":"st"}' | python3 -c 'import json,sys; print(json.load(sys.stdin)["id"])')
# Ten seconds of a walk with two checkpoints, so track and report have something to return.
python3 - "$BASE" "$KEY" "$SID" <<'PY'
import json, sys, urllib.request
base, key, sid = sys.argv[1:]
t0 = 1700000000.0
batch = {"seq": 1,
         "steps": [{"t": t0 + 0.5 * k} for k in range(1, 21)],
         "azimuth": [{"t": t0 + 0.2 * k, "azimuth_deg": 41.5} for k in range(52)],
         "checkpoints": [{"t": t0, "lat": 49.2, "lon": 16.6, "floor": 0},
                         {"t": t0 + 10, "lat": 49.20005, "lon": 16.60007, "floor": 0}]}
req = urllib.request.Request(f"{base}/v1/sessions/{sid}/batches", data=json.dumps(batch).encode(),
                             headers={"Authorization": f"Bearer {key}", "content-type": "application/json"})
urllib.request.urlopen(req).read()
PY
# Point the session-id parameter of track and report at it (other ids stay generated).
cat >"$TMP/schemathesis.toml" <<TOML
[[operations]]
include-name = ["GET /v1/sessions/{id}/track", "GET /v1/sessions/{id}/report"]
parameters = { "path.id" = "$SID" }

# The session event stream stays open (an event per change): read it briefly, not for the
# default 10 s per request.
[[operations]]
include-name = ["GET /v1/sessions/{id}/events"]
request-timeout = 2
TOML

set +e
timeout 300 "$VENV/bin/schemathesis" --config-file "$TMP/schemathesis.toml" run openapi/openapi.json \
    --url "$BASE" \
    --header "$H" \
    --checks not_a_server_error,response_schema_conformance,status_code_conformance,content_type_conformance,response_headers_conformance,ignored_auth,use_after_free \
    --max-examples "$MAX_EXAMPLES" \
    --seed 1 \
    --no-color
RC=$?
set -e
if [ $RC -ne 0 ]; then
    echo "schemathesis failed (exit $RC); server log:"; tail -n 50 "$TMP/server.log"
fi
exit $RC
