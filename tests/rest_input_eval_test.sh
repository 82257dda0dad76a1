#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce train --rest-input` (docs/gp.md, "The jaw at rest") against the same GP2 without it, scored per cycle
# by tools/rest_split. On MRDLab's L_2 (a frequency hold-out subset: trained on frequencies 0, 2, 4 at every load,
# tested on runs 11 and 33) the rest input must cut the at-rest error and the overall error by a margin; on a
# simulated pair (seed 1 train, seed 2 test) it must do no harm overall. Without the MRDLab archive
# (GRIPFORCE_SHARED_DIR) the real-data part fails: it is the point of the feature.
#   tests/rest_input_eval_test.sh GRIPFORCE_BINARY SOURCE_DIR SHARED_DIR
set -euo pipefail
gripforce=$1
src=$2
shared=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
split() { "$src/tools/rest_split" --json "$@"; }
# value JSON JAW KEY
value() { /usr/bin/python3 -c 'import json, sys; print(json.loads(sys.argv[1])[sys.argv[2]][sys.argv[3]])' "$@"; }
# check DESCRIPTION PYTHON-EXPRESSION (over the variables passed as NAME=VALUE after it)
check() {
  local what=$1 expr=$2
  shift 2
  if ! /usr/bin/python3 -c "import sys; v = dict(a.split('=') for a in sys.argv[1:]); \
v = {k: float(x) for k, x in v.items()}; sys.exit(0 if eval('$expr', {}, v) else 1)" "$@"; then
    echo "FAIL: $what ($expr with $*)"; fail=1
  else
    echo "ok: $what ($*)"
  fi
}

# --- 1. simulated pair: no harm --------------------------------------------------------------------------------
"$gripforce" sim --duration-s 20 --seed 1 -o "$work/train.log" >/dev/null
"$gripforce" sim --duration-s 10 --seed 2 -o "$work/test.log" >/dev/null
for m in base rest; do
  opt=()
  [ $m = rest ] && opt=(--rest-input)
  "$gripforce" train "$work/train.log" "${opt[@]}" --max-points 300 -q -o "$work/sim_$m.gpm" >/dev/null
  "$gripforce" eval "$work/test.log" --model "$work/sim_$m.gpm" --estimator gp2 --write-csv "$work/sim_$m.csv" \
    >/dev/null
done
shown=$("$gripforce" inspect "$work/sim_rest.gpm")
printf '%s\n' "$shown" | grep -q '^rest input: *torque: tau averaged over the last L = 0.05 rad' ||
  { echo "FAIL: inspect does not show the rest input"; fail=1; }
b=$(split "$work/sim_base.csv" "$work/test.log.truth.csv")
r=$(split "$work/sim_rest.csv" "$work/test.log.truth.csv")
echo "sim without: $b"
echo "sim with:    $r"
# Measured 2026-12-23: mean over both jaws 0.304 N without, 0.261 N with.
check "sim: every cycle scored" "n == 20000" \
  n="$(($(value "$r" left cycles) + $(value "$r" right cycles)))"
check "sim: overall mean with the rest input not worse than 1.10x without" "(l + r) <= 1.10 * (bl + br)" \
  l="$(value "$r" left mean_n)" r="$(value "$r" right mean_n)" \
  bl="$(value "$b" left mean_n)" br="$(value "$b" right mean_n)"
check "sim: a real error, not a leak of the truth" "l > 0.05 and r > 0.05" \
  l="$(value "$r" left mean_n)" r="$(value "$r" right mean_n)"

# --- 2. MRDLab L_2, frequency hold-out subset: the at-rest cycles ------------------------------------------------
archive=$shared/datasets/mrdlab-mis-tool/Tool_4_Maryland_L_2.tar.xz
if [ ! -f "$archive" ]; then
  echo "FAIL: $archive missing (set GRIPFORCE_SHARED_DIR): the real-data bound was not checked"; exit 1
fi
"$gripforce" import mrdlab "$archive" -o "$work/L_2" >/dev/null
logs=()
for f in 0 2 4; do for y in 0 1 2 3; do logs+=("$work/L_2/$f$y.log"); done; done
for m in base rest; do
  opt=()
  [ $m = rest ] && opt=(--rest-input)
  "$gripforce" train "${logs[@]}" "${opt[@]}" -q -o "$work/real_$m.gpm" >/dev/null 2>&1
  pairs=()
  for run in 11 33; do
    "$gripforce" eval "$work/L_2/$run.log" --model "$work/real_$m.gpm" --estimator gp2 \
      --write-csv "$work/real_$m.$run.csv" >/dev/null
    pairs+=("$work/real_$m.$run.csv" "$work/L_2/$run.log.truth.csv")
  done
  split --jaw left "${pairs[@]}" >"$work/real_$m.json"
done
b=$(cat "$work/real_base.json")
r=$(cat "$work/real_rest.json")
echo "L_2 without: $b"
echo "L_2 with:    $r"
# Measured 2026-12-23: at rest 1.070 N without, 0.330 N with; overall 0.570 and 0.224 N; coverage 99.1, 99.5 %;
# at-rest share of the worst 1 % 99.5 and 66.5 %.
check "L_2: at-rest mean with the rest input below 0.6x without" "r < 0.6 * b" \
  r="$(value "$r" left rest_mean_n)" b="$(value "$b" left rest_mean_n)"
check "L_2: overall mean with the rest input below 0.8x without" "r < 0.8 * b" \
  r="$(value "$r" left mean_n)" b="$(value "$b" left mean_n)"
check "L_2: fewer at-rest cycles in the worst 1 % (15 points or more)" "r < b - 15" \
  r="$(value "$r" left worst1_rest_pct)" b="$(value "$b" left worst1_rest_pct)"
check "L_2: the at-rest cycles are about 13 % of the test cycles" "10 < p < 16" p="$(value "$r" left rest_pct)"
check "L_2: +-3 sigma coverage with the rest input at least 95 %" "c >= 95" c="$(value "$r" left in_3sigma_pct)"
check "L_2: a real error, not a leak of the truth" "m > 0.05" m="$(value "$r" left mean_n)"
exit $fail
