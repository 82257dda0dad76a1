#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Session-offset calibration end to end (docs/estimators.md "Session offset"): a training session and a test
# session whose drives report torque 20 mN·m low (`sim --torque-offset-nm -0.02`), both starting with the
# same 5 s free-motion routine (`--free-start-s 5`). Bounded on both sides:
#   - `gripforce offset --reference` recovers the offset within ±0.5 mN·m on both jaws, and finds none
#     (|δ| ≤ 0.5 mN·m) between two offset-free sessions;
#   - GP2 without calibration carries a bias ≥ 0.2 N on both jaws (after the window); with the start-up
#     calibration (`eval -c` of `offset`'s reference table) |bias| ≤ 0.12 N and the mean error within 0.02 N
#     of the offset-free session's on the same cycles;
#   - the window's cycles are uncalibrated and never valid, every later cycle valid;
#   - a session that grips from its first cycle (no free motion) fails the calibration: no cycle valid.
#   tests/eval_session_offset_test.sh GRIPFORCE_BINARY
set -euo pipefail
gripforce=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
bad() { echo "FAIL: $*"; fail=1; }
sim() { "$gripforce" sim --scenario grip "$@" >/dev/null; }
sim --duration-s 60 --seed 1 --free-start-s 5 -o "$work/train.log"
sim --duration-s 30 --seed 2 --free-start-s 5 --torque-offset-nm -0.02 -o "$work/test.log"
sim --duration-s 30 --seed 2 --free-start-s 5 -o "$work/test0.log"
sim --duration-s 20 --seed 3 -o "$work/grip.log"

"$gripforce" offset "$work/train.log" --window-s 5 -o "$work/ref.toml" | tee "$work/ref.txt"
grep -q 'left jaw: reference c' "$work/ref.txt" || bad "no left reference"
grep -q 'right jaw: reference c' "$work/ref.txt" || bad "no right reference"
for t in test test0; do
  "$gripforce" offset "$work/$t.log" --window-s 5 --reference "$work/train.log" -o "$work/fix_$t.toml" \
    >"$work/fix_$t.txt"
  want=$([ $t = test ] && echo -0.02 || echo 0)
  awk -v want="$want" -v t=$t '/jaw: offset/ { n++; d = $4 - want; if (d < -5e-4 || d > 5e-4) { print t ": " $0; b = 1 } }
       END { exit (n == 2 && !b) ? 0 : 1 }' "$work/fix_$t.txt" || bad "$t: offset not recovered"
done

"$gripforce" offset --help | grep -q -- '--reference' || bad "offset --help"
# Offline too, a window that grips is refused with the reason, exit 2, and no file.
if "$gripforce" offset "$work/grip.log" --window-s 5 -o "$work/grip.toml" >"$work/grip_offset.txt" 2>&1; then
  bad "offset of a gripping window exited 0"
fi
grep -q 'no jaw could be fitted' "$work/grip_offset.txt" || { cat "$work/grip_offset.txt"; bad "offset: no reason"; }
[ ! -e "$work/grip.toml" ] || bad "offset of a gripping window wrote a file"
# A start-up reference with a jaw that cannot be fitted (its "motor" mapped to the still roll) is refused, and
# so is a config at another rate than the log.
printf '[protocol]\njaw_right_motor = 0\n' >"$work/remap.toml"
if "$gripforce" offset "$work/train.log" --window-s 5 -c "$work/remap.toml" -o "$work/one.toml" >"$work/one.txt" 2>&1 ||
  ! grep -q 'needs both jaws fitted' "$work/one.txt"; then
  cat "$work/one.txt"; bad "offset wrote a start-up reference with one jaw unfitted"
fi
printf '[loop]\ncontrol_period_us = 8000\n' >"$work/p8.toml"
if "$gripforce" offset "$work/train.log" -c "$work/p8.toml" -o "$work/p8out.toml" >"$work/p8.txt" 2>&1 ||
  ! grep -q 'median cycle period is 1.000000 ms' "$work/p8.txt"; then
  cat "$work/p8.txt"; bad "offset accepted a log at another rate than [loop]"
fi

"$gripforce" train "$work/train.log" --estimator gp2 -q -o "$work/gp2.gpm" >/dev/null
ev() { "$gripforce" eval "$1" --estimator gp2 -m "$work/gp2.gpm" --no-figures --out "$work/$2" "${@:3}" >/dev/null 2>&1 \
       || bad "eval $2"; }
ev "$work/test.log" before
ev "$work/test.log" after -c "$work/ref.toml"
ev "$work/test0.log" nooffset
# Gripping from the first cycle: the fit fails, eval says why, and nothing is scored (eval exits 2).
if "$gripforce" eval "$work/grip.log" --estimator gp2 -m "$work/gp2.gpm" -c "$work/ref.toml" --no-figures \
     --out "$work/grip" >"$work/grip.txt" 2>&1; then
  bad "eval of a session gripping from its first cycle scored cycles"
fi
grep -q 'session offset left failed: .*never valid; right failed: .*never valid' "$work/grip.txt" \
  || { cat "$work/grip.txt"; bad "the failed calibration is not reported"; }
grep -q 'not valid: left 20000, right 20000' "$work/grip.txt" || bad "a gripping window was accepted"

# "bias mean_abs valid_in_window valid_after uncalibrated_in_window" per jaw, t >= 5 s after the first cycle.
stats() {
  /usr/bin/python3 - "$work/$1/predictions.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
t0 = float(rows[0]["time_s"])
for s in "lr":
    e, vin, vafter, unc = [], 0, 0, 0
    for r in rows:
        late = float(r["time_s"]) - t0 >= 5.0
        valid = r[f"gp2_valid_{s}"] == "1"
        if late:
            vafter += valid
            if valid:
                e.append(float(r[f"gp2_force_{s}_n"]) - float(r[f"truth_{s}_n"]))
        else:
            vin += valid
            unc += r[f"gp2_uncalibrated_{s}"] == "1"
    bias = sum(e) / len(e) if e else float("nan")
    mae = sum(abs(x) for x in e) / len(e) if e else float("nan")
    print(f"{bias:.4f} {mae:.4f} {vin} {vafter} {unc}")
PY
}
for d in before after nooffset; do stats $d >"$work/$d.stats"; echo "$d: $(tr '\n' ' ' <"$work/$d.stats")"; done
paste -d' ' "$work/before.stats" "$work/after.stats" "$work/nooffset.stats" | awk '
  { b0 = $1; b1 = $6; m1 = $7; vin1 = $8; vafter1 = $9; unc1 = $10; m0 = $12
    if (b0 < 0) b0 = -b0; if (b1 < 0) b1 = -b1; d = m1 - m0; if (d < 0) d = -d
    if (b0 < 0.2) { print "jaw " NR ": bias without calibration only " $1 " N"; x = 1 }
    if (b1 > 0.12) { print "jaw " NR ": bias with calibration " $6 " N"; x = 1 }
    if (d > 0.02) { print "jaw " NR ": mean error " $7 " N against " $12 " N without offset"; x = 1 }
    if (vin1 != 0 || unc1 != 4999 && unc1 != 5000) { print "jaw " NR ": window valid " vin1 ", uncalibrated " unc1; x = 1 }
    if (vafter1 < 24999) { print "jaw " NR ": only " vafter1 " valid after the window"; x = 1 } }
  END { exit x }' || bad "calibration effect"
exit $fail
