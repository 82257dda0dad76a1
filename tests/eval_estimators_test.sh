#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce eval` runs each of the five estimators over a simulated recording. Trains GP2
# and GP3 (seed hyperparameters, and GP2 also with the default cross-validated ones) on 20 s, evaluates gp2, gp2ukf, gp3, gp3ukf and dynamic_ukf on another 6 s and
# checks that every cycle is scored with a finite, bounded error; a model of the wrong kind is refused.
#   tests/eval_estimators_test.sh GRIPFORCE_BINARY SOURCE_DIR
set -euo pipefail
gripforce=$1
src=$2
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$gripforce" sim --duration-s 20 --seed 5 -o "$work/train.log" >/dev/null
"$gripforce" sim --duration-s 6 --seed 1 -o "$work/test.log" >/dev/null
"$gripforce" train "$work/train.log" --estimator gp2 --hyper paper --max-points 200 -q -o "$work/gp2.gpm" >/dev/null
"$gripforce" train "$work/train.log" --estimator gp3 --hyper paper --max-points 200 -q -o "$work/gp3.gpm" >/dev/null
# The default hyperparameter choice (blocked cross-validation), end to end through the CLI.
"$gripforce" train "$work/train.log" --estimator gp2 --max-points 200 -q -o "$work/gp2_cv.gpm" >/dev/null
fail=0
check() {  # estimator, then the eval arguments
  local name=$1
  shift
  local out
  if ! out=$("$gripforce" eval "$work/test.log" --estimator "$name" --write-csv "$work/$name.csv" "$@" 2>&1); then
    echo "FAIL: $name: eval exited non-zero:"; echo "$out"; fail=1; return
  fi
  echo "$out" | grep -E '^(jaw|left|right) '
  # Every one of the 6000 cycles valid and scored; mean |e| < 0.6 N and p99 < 1.5 N (measured 2026-12-15: mean
  # 0.16-0.41 N, p99 0.50-1.22 N).
  if ! echo "$out" | awk -v n=6000 '
      $1 == "left" || $1 == "right" {
        rows++
        if ($2 != n || $3 != 0) { print "valid " $2 " invalid " $3; bad = 1 }
        if (!($5 + 0 == $5) || $5 >= 0.6 || $7 >= 1.5) { print $1 ": mean " $5 " p99 " $7; bad = 1 }
      }
      END { exit (rows == 2 && !bad) ? 0 : 1 }'; then
    echo "FAIL: $name: statistics out of bounds"; fail=1
  fi
  local rows
  rows=$(($(wc -l <"$work/$name.csv") - 1))
  if [ "$rows" -ne 6000 ]; then echo "FAIL: $name: $rows CSV rows, want 6000"; fail=1; fi
}
check gp2 --model "$work/gp2.gpm"
check gp2 --model "$work/gp2_cv.gpm"
check gp2ukf --model "$work/gp2.gpm"
check gp3 --model "$work/gp3.gpm"
check gp3ukf --model "$work/gp3.gpm"
check dynamic_ukf --config "$src/config/gripforced.toml"
if "$gripforce" eval "$work/test.log" --estimator gp2ukf --model "$work/gp3.gpm" >"$work/wrong.txt" 2>&1; then
  echo "FAIL: a GP3 model was accepted for gp2ukf"; fail=1
elif ! grep -q 'needs a gp2 model' "$work/wrong.txt"; then
  echo "FAIL: wrong-kind message:"; cat "$work/wrong.txt"; fail=1
fi
[ $fail -eq 0 ] && echo "eval: all five estimators scored every cycle"
exit $fail
