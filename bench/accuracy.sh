#!/usr/bin/env bash
# The leave-one-group-out accuracy tables of the README, PDR alone, Systems A and B:
#   IPIN 2023 (37 walks: logs/ + more/)  leave one trial out
#   MSFT (27 paths, 3 floors)            leave one floor out (declination at the plan's site)
#   HuMoLiRe (3 hand-held walks)         leave one walker out
#   Oxford (36 step recordings)          leave one walker out (steps only)
# Each `krok evaluate --folds` fits the step-length model on the other groups and scores
# the held-out one; the last row of each table is labelled in-sample.
#
# Usage: bash bench/accuracy.sh [OUT_DIR]   (default: target/accuracy; KROK_DATA_DIR as for the tests)
# Extra `krok evaluate` options go in KROK_EVAL_ARGS, e.g. KROK_EVAL_ARGS="--step-detector thesis".
# BASELINE=EARLIER_OUT_DIR compares every run with the same run of an earlier `accuracy.sh`
# (`krok evaluate --baseline`), e.g. before and after a change:
#   bash bench/accuracy.sh target/acc-before; <change>; BASELINE=target/acc-before bash bench/accuracy.sh target/acc-after
set -euo pipefail

ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
DATA=${KROK_DATA_DIR:-$ROOT/../shared/data}
OUT=${1:-target/accuracy}
KROK=${KROK_BIN:-$ROOT/target/release/krok}
[ -d "$DATA" ] || { echo "error: no data directory at $DATA (set KROK_DATA_DIR)" >&2; exit 1; }
[ -n "${SKIP_BUILD:-}" ] || cargo build --release --locked -p krok >&2
mkdir -p "$OUT"

# IPIN's 37 walks sit in two folders; one folder of links keeps them one evaluation.
IPIN="$OUT/ipin-logs"
rm -rf "$IPIN" && mkdir -p "$IPIN"
for f in "$DATA"/ipin2023/logs/*.txt "$DATA"/ipin2023/more/*.txt.gz; do ln -s "$(cd "$(dirname "$f")" && pwd)/$(basename "$f")" "$IPIN/"; done

run() {  # name, folds, path, extra options
    local against=()
    [ -z "${BASELINE:-}" ] || against=(--baseline "$BASELINE/$1")
    # shellcheck disable=SC2086
    "$KROK" evaluate "$3" --folds "$2" --systems a,b ${4:-} ${KROK_EVAL_ARGS:-} "${against[@]}" --out "$OUT/$1" >/dev/null
    printf '\n# %s (leave one %s out)\n\n' "$1" "$2"
    sed -n '/^### /,/^## Whole run/p' "$OUT/$1/report.md" | grep -v '^## Whole run'
    [ -z "${BASELINE:-}" ] || sed -n '/^## Against the baseline/,$p' "$OUT/$1/report.md"
}
run ipin trial "$IPIN"
# MSFT paths are in their floor plan's local metres: the plan beside them says where on
# Earth the site is, for the declination (PDR alone; the walls are not used).
run msft floor "$DATA/msft-indoor" --plans-beside-logs
run humolire walker "$DATA/humolire/data"
run oxford walker "$DATA/Oxford-step-counter-DataSet"
