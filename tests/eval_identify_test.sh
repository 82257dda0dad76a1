#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce identify` end to end: a simulated gripper with other physics than the nominal one (friction x0.7,
# lubrication 2, tube x1.5) records 30 s for training and 10 s held out (another seed); identify fits the
# dynamic UKF on the training log and `eval -c` scores it on the held-out log against the nominal parameters.
# Bounded on both sides: the identified mean |error| per jaw below the nominal one's and in [0.02, 0.15] N,
# its +-3 sigma coverage in [95, 100] %; the fitted contact lever within 5 % of the simulator's 10 mm sensor
# lever. Measured 2026-12-23: nominal 0.160 / 0.173 N, identified 0.090 / 0.076 N, coverage 100 / 100 %.
# With -o - the table alone goes to standard output. A log without a force (free scenario) and a missing log are
# refused with exit code 2 and a message.
#   tests/eval_identify_test.sh GRIPFORCE_BINARY
set -euo pipefail
gripforce=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
physics=(--friction-scale 0.7 --lubrication 2 --tube-stiffness-scale 1.5)
"$gripforce" sim --duration-s 30 --seed 1 "${physics[@]}" -o "$work/train.log" >/dev/null
"$gripforce" sim --duration-s 10 --seed 2 "${physics[@]}" -o "$work/test.log" >/dev/null
fail=0
"$gripforce" identify --help | grep -q -- '--coverage' || { echo "FAIL: identify --help"; fail=1; }
"$gripforce" identify "$work/train.log" -o "$work/dyn.toml" >"$work/identify.txt"
cat "$work/identify.txt"
grep -q '^\[dynamic_ukf\]' "$work/dyn.toml" || { echo "FAIL: no [dynamic_ukf] table"; fail=1; }
grep -q '^# logs: .*train.log' "$work/dyn.toml" || { echo "FAIL: no source logs in the header"; fail=1; }
grep -q '^#   contact_lever_m .* +- ' "$work/dyn.toml" || { echo "FAIL: no fitted value +- SE in the header"; fail=1; }
lever=$(awk -F' = ' '$1 == "contact_lever_m" { print $2 }' "$work/dyn.toml")
if ! awk -v l="$lever" 'BEGIN { exit (l > 0.0095 && l < 0.0105) ? 0 : 1 }'; then
  echo "FAIL: contact_lever_m $lever, want 0.01 +- 5 %"; fail=1
fi
score() {  # score OUT.txt: "mean_left mean_right cov_left cov_right"
  awk '$1 == "left" || $1 == "right" { sub("%", "", $10); m[$1] = $5; c[$1] = $10 }
       END { print m["left"], m["right"], c["left"], c["right"] }' "$1"
}
"$gripforce" eval "$work/test.log" --estimator dynamic_ukf >"$work/nominal.txt"
"$gripforce" eval "$work/test.log" --estimator dynamic_ukf -c "$work/dyn.toml" >"$work/identified.txt"
read -r nl nr _ _ < <(score "$work/nominal.txt")
read -r il ir cl cr < <(score "$work/identified.txt")
echo "nominal mean $nl / $nr N; identified mean $il / $ir N, coverage $cl / $cr %"
if ! awk -v nl="$nl" -v nr="$nr" -v il="$il" -v ir="$ir" -v cl="$cl" -v cr="$cr" 'BEGIN {
       ok = il < nl && ir < nr && il >= 0.02 && ir >= 0.02 && il <= 0.15 && ir <= 0.15
       ok = ok && cl >= 95 && cr >= 95 && cl <= 100 && cr <= 100
       exit ok ? 0 : 1 }'; then
  echo "FAIL: identified dynamic UKF out of bounds"; fail=1
fi

# -o -: the table alone on standard output (the report on standard error).
first=$("$gripforce" identify "$work/train.log" --no-noise -o - 2>/dev/null | grep -v '^#' | head -n 1)
[ "$first" = "[dynamic_ukf]" ] || { echo "FAIL: -o -: standard output starts with '$first'"; fail=1; }

# Refusals: no force in the log (free motion, true force 0 but sensor noise: the grip never shows in the
# torque), and a missing log.
"$gripforce" sim --scenario free --duration-s 5 --seed 3 -o "$work/free.log" >/dev/null
if "$gripforce" identify "$work/free.log" -o "$work/free.toml" >"$work/free.txt" 2>&1; then
  echo "FAIL: a log without grip was accepted"; fail=1
elif ! grep -q 'grip force does not show in the motor torque' "$work/free.txt"; then
  echo "FAIL: no-grip message:"; cat "$work/free.txt"; fail=1
fi
[ ! -e "$work/free.toml" ] || { echo "FAIL: an output was written after an error"; fail=1; }
set +e
"$gripforce" identify "$work/missing.log" -o "$work/x.toml" >"$work/missing.txt" 2>&1
rc=$?
set -e
[ $rc -eq 2 ] || { echo "FAIL: missing log: exit $rc, want 2"; cat "$work/missing.txt"; fail=1; }
exit $fail
