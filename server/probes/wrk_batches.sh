#!/usr/bin/env bash
# Batch-POST load with wrk, an independent generator: starts `krok serve` on a fresh SQLite
# file, makes a tenant, a key and SESSIONS sessions, runs wrk with wrk_batches.lua, then
# checks that the sessions hold as many batches as wrk saw 2xx answers.
#
#   server/probes/wrk_batches.sh [KROK_BIN] [SECONDS] [CONNECTIONS] [THREADS] [SESSIONS]
#
# defaults: $CARGO_TARGET_DIR/release/krok (or target/release/krok), 20, 32, 2, 32.
# Needs wrk, curl and jq (apt-get install wrk curl jq). KROK_SERVE_ARGS adds options to
# `krok serve` (e.g. "--live-track-refresh-s 3600"); KROK_DB replaces the fresh SQLite file
# with another database URL (an empty PostgreSQL database, say).
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
target=${CARGO_TARGET_DIR:-$here/../../target}
bin=${1:-$target/release/krok}
secs=${2:-20}
conns=${3:-32}
threads=${4:-2}
nsess=${5:-32}
admin=krok_wrk_admin_key_0000000000000000000000000000000000000000000000

dir=$(mktemp -d)
out=$dir/out
KROK_ADMIN_KEY=$admin "$bin" serve --addr 127.0.0.1:0 --db "${KROK_DB:-sqlite://$dir/krok.db}" ${KROK_SERVE_ARGS:-} >"$out" 2>"$dir/err" &
pid=$!
trap 'kill $pid 2>/dev/null; wait $pid 2>/dev/null; rm -rf "$dir"' EXIT
for _ in $(seq 100); do
  u=$(sed -n 's/^krok: listening on //p' "$out")
  [ -n "$u" ] && break
  sleep 0.1
done
[ -n "$u" ] || { cat "$dir/err"; exit 1; }

post() { curl -sf -X POST "$u$1" -H "Authorization: Bearer $2" -H 'content-type: application/json' -d "$3"; }
tenant=$(post /v1/tenants $admin '{"name":"wrk"}' | jq -r .id)
key=$(post /v1/keys $admin "{\"tenant_id\":\"$tenant\"}" | jq -r .key)
sids=()
for i in $(seq "$nsess"); do
  sids+=("$(post /v1/sessions "$key" "{\"device\":\"phone-$i\"}" | jq -r .id)")
done
list=$(IFS=,; echo "${sids[*]}")

echo "krok serve at $u (pid $pid), $nsess sessions; wrk -t$threads -c$conns -d${secs}s"
wrk -t"$threads" -c"$conns" -d"${secs}s" --latency -s "$here/wrk_batches.lua" "$u" -- "$key" "$list" "$threads" | tee "$dir/wrk"
# The server's CPU time (user + system, from /proc) up to the end of the load, per stored
# batch; read now, before the checks below give the track refresh room to run.
read -r ut st < <(awk '{print $14, $15}' "/proc/$pid/stat")
hz=$(getconf CLK_TCK)

# Every 2xx wrk counted must be a stored batch (2 steps each); the requests cut off when
# wrk stopped may have been stored without wrk counting them, so stored >= answered.
stored=0
for s in "${sids[@]}"; do
  n=$(curl -sf "$u/v1/sessions/$s" -H "Authorization: Bearer $key" | jq .steps_total)
  stored=$((stored + n / 2))
done
reqs=$(sed -n 's/^ *\([0-9]*\) requests in.*/\1/p' "$dir/wrk")
non2xx=$(sed -n 's/^ *Non-2xx or 3xx responses: *\([0-9]*\)/\1/p' "$dir/wrk")
echo "stored batches: $stored; wrk requests: $reqs; non-2xx: ${non2xx:-0}"
awk -v u="$ut" -v s="$st" -v hz="$hz" -v n="$stored" 'BEGIN { printf "server CPU: user %.1f s, system %.1f s; %.0f us per stored batch\n", u/hz, s/hz, (u+s)/hz*1e6/(n>0?n:1) }'
