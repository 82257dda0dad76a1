#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce eval` runs each of the five estimators over a simulated recording. Trains GP2
# and GP3 (seed hyperparameters, and GP2 also with the default cross-validated ones) on 20 s, evaluates gp2, gp2ukf, gp3, gp3ukf and dynamic_ukf on another 6 s and
# checks that every cycle is scored with a finite, bounded error; a model of the wrong kind is refused. A
# capture of the force frames (--forces) that starts late, runs on another clock or misses a chunk is scored as
# exactly its cycles; one of another model or log, and a log without truth, are refused.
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

# --forces: a capture of gripforced's force frames (here the offline replay's, which equal the daemon's bit for
# bit) is placed on the log's cycles by its forces, wherever it starts and whatever its clock.
"$gripforce" eval "$work/test.log" -m "$work/gp2.gpm" --write-forces "$work/forces.log" \
  --write-csv "$work/offline.csv" >/dev/null
capture_check() {  # name, capture, the offline CSV's rows (cycles) it holds as sed addresses
  local name=$1 capture=$2
  shift 2
  local out
  if ! out=$("$gripforce" eval "$work/test.log" --forces "$capture" -m "$work/gp2.gpm" \
    --write-csv "$work/$name.csv" 2>&1); then
    echo "FAIL: --forces $name: exit non-zero:"; echo "$out"; fail=1; return
  fi
  echo "$out" | grep -E '^aligned' || { echo "FAIL: --forces $name: no alignment line"; fail=1; }
  # Scored as exactly those cycles: the same force, σ, flags and truth per row, and the same table.
  local want
  want=$(for range in "$@"; do sed -n "${range}p" "$work/offline.csv"; done | cut -d, -f2-)
  if [ "$(tail -n +2 "$work/$name.csv" | cut -d, -f2-)" != "$want" ]; then
    echo "FAIL: --forces $name: rows differ from the offline rows of those cycles"; fail=1
  fi
  local table expected
  table=$(echo "$out" | awk '$1 == "left" || $1 == "right" { print $1, $2, $5, $8 }')
  expected=$(echo "$want" | awk -F, '
    { for (j = 0; j < 2; j++) { e = $(2 + 3 * j) - $(8 + j); if (e < 0) e = -e; s[j] += e; if (e > m[j]) m[j] = e } n++ }
    END { printf "left %d %.3f %.3f\nright %d %.3f %.3f\n", n, s[0] / n, m[0], n, s[1] / n, m[1] }')
  if [ "$table" != "$expected" ]; then
    echo "FAIL: --forces $name: table"; echo "$table"; echo "want (from the offline CSV):"; echo "$expected"; fail=1
  fi
}
# Late start: the first 2000 cycles (4000 frames) not captured, and the capture's clock offset and 4x slower
# (a paced canplayer replay captured later).
tail -n +4001 "$work/forces.log" >"$work/late.log"
awk '{ t = substr($1, 2, length($1) - 2); if (NR == 1) t0 = t; printf "(%.6f) %s %s\n", 5000 + (t - t0) * 4, $2, $3 }' \
  "$work/late.log" >"$work/late_slow.log"
capture_check late "$work/late.log" 2002,6001
capture_check late_slow "$work/late_slow.log" 2002,6001
# A middle chunk missing: cycles 0-999 and 3000-5999.
(head -n 2000 "$work/forces.log"; tail -n +6001 "$work/forces.log") >"$work/gap.log"
capture_check gap "$work/gap.log" 2,1001 3002,6001
refused() {  # name, message expected, then the eval arguments
  local name=$1 message=$2
  shift 2
  local out rc=0
  out=$("$gripforce" eval "$@" 2>&1) || rc=$?
  if [ $rc -ne 2 ] || ! echo "$out" | grep -q -- "$message" || echo "$out" | grep -qE '^(left|right) '; then
    echo "FAIL: $name: want exit 2, '$message' and no table; got exit $rc:"; echo "$out"; fail=1
  else
    echo "refused ($name): $(echo "$out" | grep -- "$message" | cut -c1-150)..."
  fi
}
refused "capture of another model" "do not match the offline replay" "$work/test.log" --forces "$work/late.log" \
  -m "$work/gp2_cv.gpm"
"$gripforce" eval "$work/train.log" -m "$work/gp2.gpm" --write-forces "$work/train_forces.log" >/dev/null
head -n 6000 "$work/train_forces.log" >"$work/other.log"
refused "capture of another log" "do not match the offline replay" "$work/test.log" --forces "$work/other.log" \
  -m "$work/gp2.gpm"
refused "the log as its own capture" "has no force frames (IDs 0x210, 0x211" "$work/test.log" \
  --forces "$work/test.log" -m "$work/gp2.gpm"
refused "capture without the model" "give the model gripforced ran" "$work/test.log" --forces "$work/late.log"
# No truth: a motor-only recording (the robot in use) has nothing to score against.
"$gripforce" retime "$work/test.log" --motor-only --period-us 1000 -o "$work/motor_only.log" >/dev/null
refused "motor-only log" "has no force-sensor frames (ID 0x300) and no truth CSV" "$work/motor_only.log" \
  -m "$work/gp2.gpm"
# A truth CSV with no force for either jaw: nothing scored is an error, not a table of zeros.
awk -F, -v OFS=, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^force_true_[lr]_n$/) c[i] = 1; print; next }
  { for (i in c) $i = "nan"; print }' "$work/test.log.truth.csv" >"$work/nan.csv"
refused "truth without forces" "nothing scored" "$work/test.log" -m "$work/gp2.gpm" --truth "$work/nan.csv"
[ $fail -eq 0 ] && echo "eval: all five estimators scored every cycle; captures aligned or refused"
exit $fail
