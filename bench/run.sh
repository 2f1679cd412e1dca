#!/usr/bin/env bash
# Krok vs. the Indoor Location Competition 2.0 reference PDR: throughput on the 27 MSFT paths
# of the data directory (KROK_DATA_DIR, default ../shared/data), and Krok on a simulated 1-hour 100 Hz native log.
#
# Usage: bash bench/run.sh
# Environment: RUNS (best of, default 5), SIM_RUNS (default 3), SKIP_BUILD=1 (use the existing
# target/release/krok), KROK_BIN=PATH (time another krok binary), KEEP_TMP=1 (keep the temp dir).
#
# Fairness: the reference runs all 27 files RUNS times inside one Python process (interpreter
# start and imports excluded) and reports its best pass; Krok runs its whole loop over the same
# 27 decompressed files RUNS times and reports its best: once as one `krok track` process
# given all 27 files (it runs them on all cores, as a user batch-processing logs would), and
# once as one process per file (process start included, one core at a time).
# MB = 10^6 bytes of decompressed log text for both.
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
RUNS=${RUNS:-5}
SIM_RUNS=${SIM_RUNS:-3}
VENV=bench/.venv
PY=$VENV/bin/python
KROK=${KROK_BIN:-$ROOT/target/release/krok}
DATA=${KROK_DATA_DIR:-$ROOT/../shared/data}

say() { printf '== %s\n' "$*" >&2; }
die() { printf 'error: %s\n' "$*" >&2; exit 1; }
show_log() {  # the first lines of a command's output, indented, or say there was none
    if [ -s "$1" ]; then sed 's/^/       | /' "$1" | head -20 >&2; else echo "       | (no output)" >&2; fi
}

# --- (a) numpy/scipy in a private venv (idempotent) -------------------------------------------
if ! { [ -x "$PY" ] && "$PY" -c 'import numpy, scipy' 2>/dev/null; }; then
    say "creating $VENV with numpy and scipy"
    python3 -m venv "$VENV" || die "python3 -m venv failed (is python3-venv installed?)"
    "$PY" -m pip install --quiet --disable-pip-version-check numpy scipy \
        || die "pip install numpy scipy failed"
fi
NUMPY_V=$("$PY" -c 'import numpy, scipy; print(f"numpy {numpy.__version__}, scipy {scipy.__version__}")')

# --- (b) Krok in release ----------------------------------------------------------------------
if [ "${SKIP_BUILD:-0}" != 1 ]; then
    say "cargo build --release -p krok"
    cargo build --release -p krok >&2 || die "cargo build --release -p krok failed"
fi
[ -x "$KROK" ] || die "$KROK not found (build it, or unset SKIP_BUILD)"

# --- (c) the 27 MSFT paths, decompressed ------------------------------------------------------
TMP=$(mktemp -d "${TMPDIR:-/tmp}/krok-bench.XXXXXX")
if [ "${KEEP_TMP:-0}" = 1 ]; then say "temp dir kept: $TMP"; else trap 'rm -rf "$TMP"' EXIT; fi
mkdir -p "$TMP/msft"
shopt -s nullglob
SRC=("$DATA"/msft-indoor/*/*/path_data_files/*.txt "$DATA"/msft-indoor/*/*/path_data_files/*.txt.gz)
[ ${#SRC[@]} -eq 27 ] || die "expected 27 MSFT path files under $DATA/msft-indoor (set KROK_DATA_DIR), found ${#SRC[@]}"
for f in "${SRC[@]}"; do
    # site_floor_name.txt keeps the names unique and readable
    rel=${f#"$DATA"/msft-indoor/}
    site=${rel%%/*}; rest=${rel#*/}; floor=${rest%%/*}
    gunzip -cf "$f" > "$TMP/msft/${site}_${floor}_$(basename "$f" .gz)"
done
TXT=("$TMP"/msft/*.txt)
MSFT_BYTES=$(cat "${TXT[@]}" | wc -c)
MSFT_MB=$(awk -v b="$MSFT_BYTES" 'BEGIN { printf "%.2f", b / 1e6 }')

TIMER=$(command -v hyperfine >/dev/null 2>&1 && echo hyperfine || echo 'date +%s.%N')
now() { date +%s.%N; }
elapsed() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.6f", b - a }'; }
min_of() { awk -v a="$1" -v b="$2" 'BEGIN { print (a == "" || b < a) ? b : a }'; }

# Times "$@" (a command line) best of N; prints seconds. hyperfine when installed.
best_of() {
    local n=$1; shift
    if command -v hyperfine >/dev/null 2>&1; then
        local json=$TMP/hyperfine.json
        hyperfine --style none --warmup 1 --runs "$n" --export-json "$json" \
            "$(printf '%q ' "$@")" >&2 || return 1
        "$PY" -c 'import json, sys; print("%.6f" % min(json.load(open(sys.argv[1]))["results"][0]["times"]))' "$json"
    else
        local best="" t0 t1 i
        for ((i = 0; i < n; i++)); do
            t0=$(now); "$@" || return 1; t1=$(now)
            best=$(min_of "$best" "$(elapsed "$t0" "$t1")")
        done
        echo "$best"
    fi
}

# --- (d) reference over the 27 files ----------------------------------------------------------
say "reference PDR: $RUNS passes over ${#TXT[@]} files in one Python process"
REF_JSON=$TMP/reference.json
"$PY" bench/reference_pdr.py "${TXT[@]}" --repeat "$RUNS" --json > "$REF_JSON" \
    || die "bench/reference_pdr.py failed"
read -r REF_S REF_MBPS REF_ACC < <("$PY" - "$REF_JSON" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))["summary"]
acc = f"median={s['median_m']:.2f}m,P75={s['p75_m']:.2f}m,dist{100*s['median_distance_overestimate']:+.0f}%"
print(f"{s['seconds']:.4f} {s['mb_per_s']:.1f} {acc}")
EOF
)

# --- (d) Krok over the same files -------------------------------------------------------------
FAIL=0
KROK_S=n/a; KROK_MBPS=n/a; RATIO=n/a; START_S=n/a; NET=n/a; BATCH_S=n/a; BATCH_MBPS=n/a; BATCH_RATIO=n/a
# The contract: krok track FILE --format msft --system b --output csv --out PATH. The current
# binary may predate it, so check it once writing a real file: exit 0 is not enough.
check=$TMP/check.csv
if ! "$KROK" track "${TXT[0]}" --format msft --system b --output csv --out "$check" \
        > "$TMP/check.log" 2>&1 || [ ! -s "$check" ]; then
    printf 'error: %s lacks `krok track FILE --format msft --system b --output csv --out PATH`\n' "$KROK" >&2
    printf '       (exit status non-zero or no CSV written). Its output:\n' >&2
    show_log "$TMP/check.log"
    FAIL=1
else
    # Each loop is a small script so that hyperfine and the fallback time the same thing (one
    # bash start included in both, and in the start-up baseline below, which cancels it).
    printf '#!/usr/bin/env bash\nset -e\nfor f in %q/msft/*.txt; do %q track "$f" --format msft --system b --output csv --out /dev/null; done\n' \
        "$TMP" "$KROK" > "$TMP/krok_msft_loop.sh"
    # What 27 process starts cost on their own (krok --version), to show how much of Krok's
    # time is process start rather than work; it is reported, not subtracted from the ratio.
    printf '#!/usr/bin/env bash\nset -e\nfor f in %q/msft/*.txt; do %q --version > /dev/null; done\n' \
        "$TMP" "$KROK" > "$TMP/krok_start_loop.sh"
    printf '#!/usr/bin/env bash\nset -e\n%q track %q/msft/*.txt --format msft --system b --output csv --out-dir %q/out\n' \
        "$KROK" "$TMP" "$TMP" > "$TMP/krok_msft_batch.sh"
    chmod +x "$TMP/krok_msft_loop.sh" "$TMP/krok_start_loop.sh" "$TMP/krok_msft_batch.sh"
    say "krok track, all files in one process: best of $RUNS ($TIMER)"
    BATCH_S=$(best_of "$RUNS" "$TMP/krok_msft_batch.sh") || { FAIL=1; BATCH_S=n/a; }
    if [ "$BATCH_S" != n/a ]; then
        BATCH_MBPS=$(awk -v b="$MSFT_BYTES" -v s="$BATCH_S" 'BEGIN { printf "%.1f", b / 1e6 / s }')
        BATCH_RATIO=$(awk -v k="$BATCH_MBPS" -v r="$REF_MBPS" 'BEGIN { printf "%.1fx", k / r }')
    fi
    say "krok track: best of $RUNS loops over ${#TXT[@]} files ($TIMER)"
    KROK_S=$(best_of "$RUNS" "$TMP/krok_msft_loop.sh") || { FAIL=1; KROK_S=n/a; }
    START_S=$(best_of "$RUNS" "$TMP/krok_start_loop.sh" 2>/dev/null) || START_S=n/a
    if [ "$KROK_S" != n/a ]; then
        KROK_MBPS=$(awk -v b="$MSFT_BYTES" -v s="$KROK_S" 'BEGIN { printf "%.1f", b / 1e6 / s }')
        RATIO=$(awk -v k="$KROK_MBPS" -v r="$REF_MBPS" 'BEGIN { printf "%.1fx", k / r }')
        if [ "$START_S" != n/a ]; then
            NET=$(awk -v b="$MSFT_BYTES" -v s="$KROK_S" -v z="$START_S" -v r="$REF_MBPS" \
                'BEGIN { if (s > z) printf "%.1f MB/s = %.1fx", b / 1e6 / (s - z), b / 1e6 / (s - z) / r; else print "n/a" }')
        fi
    else
        echo "error: krok track failed while timing" >&2
    fi
fi

# --- (e) simulated 1-hour 100 Hz native log ---------------------------------------------------
SIM_DIR=$TMP/sim
SIM_S=n/a; SIM_MB=n/a; SIM_MBPS=n/a
if ! "$KROK" simulate --scenario walk --duration 3600 --out "$SIM_DIR" > "$TMP/sim.log" 2>&1 \
        || [ -z "$(ls -A "$SIM_DIR" 2>/dev/null)" ]; then
    printf 'error: %s lacks `krok simulate --scenario walk --duration 3600 --out DIR`\n' "$KROK" >&2
    printf '       (exit status non-zero or nothing written to DIR). Its output:\n' >&2
    show_log "$TMP/sim.log"
    FAIL=1
else
    SIM_BYTES=$(du -sb "$SIM_DIR" | cut -f1)
    SIM_MB=$(awk -v b="$SIM_BYTES" 'BEGIN { printf "%.1f", b / 1e6 }')
    if ! "$KROK" track "$SIM_DIR" --format native --output csv --out "$TMP/sim.csv" \
            > "$TMP/simtrack.log" 2>&1 || [ ! -s "$TMP/sim.csv" ]; then
        printf 'error: `krok track DIR --format native --output csv --out PATH` failed or wrote nothing:\n' >&2
        show_log "$TMP/simtrack.log"
        FAIL=1
    else
        say "krok track (native, 1 h): best of $SIM_RUNS"
        SIM_S=$(best_of "$SIM_RUNS" "$KROK" track "$SIM_DIR" --format native --output csv --out /dev/null) \
            || { FAIL=1; SIM_S=n/a; }
        [ "$SIM_S" = n/a ] || SIM_MBPS=$(awk -v b="$SIM_BYTES" -v s="$SIM_S" 'BEGIN { printf "%.1f", b / 1e6 / s }')
    fi
fi

# --- report ------------------------------------------------------------------------------------
echo
echo "Krok benchmark ($(nproc) cores; $NUMPY_V; timer: $TIMER)"
printf '%-44s %10s %10s %10s %s\n' "run" "MB" "best s" "MB/s" "notes"
printf '%-44s %10s %10s %10s %s\n' "reference PDR, 27 MSFT paths (best of $RUNS)" "$MSFT_MB" "$REF_S" "$REF_MBPS" "in-process; $REF_ACC"
printf '%-44s %10s %10s %10s %s\n' "krok track --system b, 27 files, one process" "$MSFT_MB" "$BATCH_S" "$BATCH_MBPS" "all cores; ratio $BATCH_RATIO (target >= 5x)"
printf '%-44s %10s %10s %10s %s\n' "krok track --system b, one process per file" "$MSFT_MB" "$KROK_S" "$KROK_MBPS" "one core; ratio $RATIO"
printf '%-44s %10s %10s %10s %s\n' "  of which process start (27 x krok --version)" "" "$START_S" "" "without it: $NET"
printf '%-44s %10s %10s %10s %s\n' "krok track native, 1 h 100 Hz (best of $SIM_RUNS)" "$SIM_MB" "$SIM_S" "$SIM_MBPS" "target < 1 s"
if [ "$FAIL" != 0 ]; then
    echo "some runs failed (see errors above)" >&2
    exit 1
fi
