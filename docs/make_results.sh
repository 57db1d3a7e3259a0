#!/usr/bin/env bash
# Regenerate docs/results/ and docs/RESULTS.md (run by `make results`, which sources the venv and
# the colcon install first). Everything is measured here; nothing is copied from elsewhere.
#
#   docs/results/library.{json,md}            scenario library, all methods, the scenarios' own
#                                             turn-rate limits (DeepC: 0.1 rad/s)
#   docs/results/paper.{json,md}              the same at --vehicle-turn-rate 0.5 (paper §3
#                                             comparison: saturation hides nothing)
#   docs/results/paper_course.png             Fig. 11-style paths, paper-like scenario, 0.5 rad/s
#   docs/results/paper_course_turn_rate.png   Fig. 12-style turn-rate setpoints, same runs
#   docs/results/axis.{json,md}               symmetric-axis approaches, lateral offsets 0-20 m,
#                                             0.5 rad/s
#   docs/results/montecarlo.{json,md}         MC_SEEDS random scenarios (default 1000), all methods
#   docs/results/perf.{json,md}               benchmark --perf
#   docs/results/revision.txt                 the source revision measured
#   docs/RESULTS.md                           the results section (tables, pictures, targets)
#   README.md                                 its results block (between the results markers)
#
# Environment: MC_SEEDS (default 1000), MC_SEED0 (first seed, default 0), WORKERS (default 2),
# REV (source revision written into RESULTS.md; default: git describe --always --dirty).
# Outputs are built in a temporary directory and moved into place only when every step worked.
set -euo pipefail

cd "$(dirname "$0")/.."
MC_SEEDS=${MC_SEEDS:-1000}
MC_SEED0=${MC_SEED0:-0}
WORKERS=${WORKERS:-2}
PY=${PYTHON:-python3}
if command -v benchmark >/dev/null 2>&1; then
  BENCH=(benchmark)
else
  BENCH=("$PY" -m deepc_avoidance.cli.benchmark)
fi
BENCH+=(--workers "$WORKERS")
STEP=("$PY" -m deepc_avoidance.evaluation.make_results)   # the report steps (no benchmark run)

# The revision measured is the one at the start (the tree may change while this runs).
REV=${REV:-$(git describe --always --dirty 2>/dev/null || echo unknown)}

TMP=$(mktemp -d "${TMPDIR:-/tmp}/make_results.XXXXXX")
trap 'rm -rf "$TMP"' EXIT
OUT="$TMP/results"
mkdir -p "$OUT" "$TMP/axis"
echo "$REV" > "$OUT/revision.txt"
LIB=(config/scenarios/*.yaml)

elapsed() {  # run a command, append "<name> <seconds>" to the timing file
  local name=$1; shift
  local t0; t0=$(date +%s.%N)
  "$@"
  awk -v a="$t0" -v b="$(date +%s.%N)" -v n="$name" 'BEGIN { printf "%s %.1f\n", n, b - a }' >> "$OUT/timing.txt"
}

echo "== scenario library (own turn-rate limits)" >&2
elapsed library "${BENCH[@]}" --scenario "${LIB[@]}" --json "$OUT/library.json" \
  --markdown "$OUT/library.md" > "$TMP/library.txt"

echo "== paper comparison (--vehicle-turn-rate 0.5)" >&2
elapsed paper "${BENCH[@]}" --scenario "${LIB[@]}" --vehicle-turn-rate 0.5 \
  --json "$OUT/paper.json" --markdown "$OUT/paper.md" > "$TMP/paper.txt"

echo "== paper-like scenario pictures" >&2
"${BENCH[@]}" --scenario config/scenarios/paper_course.yaml --vehicle-turn-rate 0.5 \
  --plot "$OUT/paper_course.png" --no-progress > /dev/null

echo "== symmetric-axis approaches" >&2
"${STEP[@]}" axis-scenarios config/scenarios/symmetric_axis.yaml "$TMP/axis"
"${BENCH[@]}" --scenario "$TMP"/axis/*.yaml --vehicle-turn-rate 0.5 \
  --json "$OUT/axis.json" --markdown "$OUT/axis.md" > "$TMP/axis.txt"

echo "== Monte Carlo: $MC_SEEDS seeds from $MC_SEED0" >&2
elapsed montecarlo "${BENCH[@]}" --random "$MC_SEEDS" --seed "$MC_SEED0" \
  --json "$OUT/montecarlo.json" --markdown "$OUT/montecarlo.md" > "$TMP/montecarlo.txt"

echo "== perf" >&2
"${BENCH[@]}" --perf --json "$OUT/perf.json" --markdown "$OUT/perf.md" > "$TMP/perf.txt"

echo "== RESULTS.md and the README's results block" >&2
"${STEP[@]}" report "$OUT" "$MC_SEEDS" "$MC_SEED0" > "$TMP/RESULTS.md"
"${STEP[@]}" readme "$OUT" README.md > "$TMP/README.md"

rm -rf docs/results.new
mv "$OUT" docs/results.new
rm -rf docs/results
mv docs/results.new docs/results
mv "$TMP/RESULTS.md" docs/RESULTS.md
mv "$TMP/README.md" README.md
echo "wrote docs/results/, docs/RESULTS.md and the results block of README.md" >&2
