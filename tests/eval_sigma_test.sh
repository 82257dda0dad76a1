#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The σ on the wire is that of the true force, calibrated by blocked cross-validation, and eval scores it with
# the matching σ (docs/gp.md "Honest σ", docs/evaluation.md). On the seed protocol (train 50 s seed 1, test 40 s
# seed 2, free motion 10 s seed 3, as tools/reproduce) it checks, each bounded on both sides:
#   - training: κ brings the blocked-CV ±3σ share to 99.5-99.8 % on both jaws, sensor noise 0.05 N ± 10 %
#     (the simulator's --force-noise-n default);
#   - eval against the noise-free truth: σ_truth < 1 mN (contact kinks) and GP2's ±3σ coverage in [97, 100) % per jaw or in
#     [97, 100] % with a χ² mean of at most 1 (σ neither too narrow nor wasted); GP3UKF covers ≥ 95 % (its
#     filtered σ used to be over-confident) with a χ² mean ≥ 0.3 (nor 2× too wide; measured 0.63-0.77);
#   - eval against the sensor frames (--sensor-truth): σ_truth 0.05 N ± 10 % and the coverage within 0.5 % of
#     the noise-free truth's (the matching σ: without σ_truth a sensor's noise would count as estimate error);
#   - the OOD flag on free motion (the right jaw's worst case: a friction regime never trained): catches
#     ≥ 50 % of the |e| > 3σ cycles and flags ≤ 5 % of the good ones; on the test log ≤ 5 % false flags.
#   tests/eval_sigma_test.sh GRIPFORCE_BINARY
set -euo pipefail
gripforce=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$gripforce" sim --scenario grip --duration-s 50 --seed 1 -o "$work/train.log" >/dev/null
"$gripforce" sim --scenario grip --duration-s 40 --seed 2 -o "$work/test.log" >/dev/null
"$gripforce" sim --scenario free --duration-s 10 --seed 3 -o "$work/free.log" >/dev/null
fail=0
bad() { echo "FAIL: $*"; fail=1; }

for e in gp2 gp3; do
  "$gripforce" train "$work/train.log" --estimator $e -q -o "$work/$e.gpm" >"$work/train_$e.txt"
  grep 'sigma of the true force' "$work/train_$e.txt"
  awk '/sigma of the true force/ {
         n++
         split($0, a, "-> "); after = a[2] + 0
         split($0, b, "sensor noise "); noise = b[2] + 0
         if (after < 99.5 || after > 99.8) { print "CV coverage after calibration " after " %"; bad = 1 }
         if (noise < 0.045 || noise > 0.055) { print "sensor noise " noise " N"; bad = 1 }
       }
       END { exit (n == 2 && !bad) ? 0 : 1 }' "$work/train_$e.txt" || bad "$e: calibration"
done

# summary.json fields of one estimator: "jaw within_3sigma chi2_mean truth_noise catch false beyond" lines.
fields() {  # report_dir estimator
  /usr/bin/python3 - "$1/summary.json" "$2" <<'EOF'
import json, sys
s = json.load(open(sys.argv[1]))
for est in s["estimators"]:
    if est["label"] != sys.argv[2]:
        continue
    for jaw in ("left", "right"):
        j = est["jaws"][jaw]
        f = j["ood_flag"]
        none = lambda v: -1 if v is None else v
        print(jaw, j["error"]["within_3sigma"], j["chi2"]["mean"], j["error"]["truth_noise_sd_n"],
              none(f["catch_rate"]), none(f["false_flag_rate"]), f["beyond_3sigma"])
EOF
}

"$gripforce" eval "$work/test.log" --estimator gp2,gp3ukf -m "$work/gp2.gpm" -m "$work/gp3.gpm" --no-figures \
  --out "$work/test" >/dev/null 2>&1 || bad "eval test.log"
"$gripforce" eval "$work/test.log" --sensor-truth --estimator gp2 -m "$work/gp2.gpm" --no-figures \
  --out "$work/test_sensor" >/dev/null 2>&1 || bad "eval test.log --sensor-truth"
"$gripforce" eval "$work/free.log" --estimator gp2 -m "$work/gp2.gpm" --no-figures --out "$work/free" \
  >/dev/null 2>&1 || bad "eval free.log"

echo "gp2 test (jaw coverage chi2_mean truth_noise catch false beyond):"
fields "$work/test" gp2 | tee "$work/gp2_test.txt"
awk '{ if ($4 > 1e-3) { print $1 ": truth noise " $4 " for a noise-free truth"; bad = 1 }
       if ($2 < 0.97 || ($2 == 1 && $3 > 1)) { print $1 ": coverage " $2 " chi2 mean " $3; bad = 1 }
       if ($6 > 0.05) { print $1 ": false flags " $6; bad = 1 } }
     END { exit (NR == 2 && !bad) ? 0 : 1 }' "$work/gp2_test.txt" || bad "gp2 on test.log"
echo "gp3ukf test:"
fields "$work/test" gp3ukf | tee "$work/gp3ukf_test.txt"
awk '$2 < 0.95 || $3 < 0.3 { print $1 ": coverage " $2 " chi2 mean " $3; bad = 1 }
     END { exit (NR == 2 && !bad) ? 0 : 1 }' \
  "$work/gp3ukf_test.txt" || bad "gp3ukf on test.log"
echo "gp2 test, scored against the sensor frames:"
fields "$work/test_sensor" gp2 | tee "$work/gp2_sensor.txt"
paste "$work/gp2_test.txt" "$work/gp2_sensor.txt" |
  awk '{ if ($11 < 0.045 || $11 > 0.055) { print $1 ": sensor noise " $11; bad = 1 }
         d = $9 - $2; if (d < -0.005 || d > 0.005) { print $1 ": coverage against the sensor " $9 ", truth " $2; bad = 1 } }
       END { exit (NR == 2 && !bad) ? 0 : 1 }' || bad "gp2 against the sensor"
echo "gp2 free motion:"
fields "$work/free" gp2 | tee "$work/gp2_free.txt"
awk '$1 == "right" { n++; if ($7 < 100 || $5 < 0.5 || $6 > 0.05) { print "beyond " $7 " catch " $5 " false " $6; bad = 1 } }
     END { exit (n == 1 && !bad) ? 0 : 1 }' "$work/gp2_free.txt" || bad "OOD flag on free motion"

# A version-1 model (σ of a measured force) is refused with the reason.
/usr/bin/python3 - "$work/gp2.gpm" "$work/v1.gpm" <<'EOF'
import sys
b = bytearray(open(sys.argv[1], "rb").read())
b[8] = 1
open(sys.argv[2], "wb").write(b)
EOF
if out=$("$gripforce" inspect "$work/v1.gpm" 2>&1); then bad "a version-1 model was accepted"; fi
echo "$out" | grep -q "unsupported model format version 1" || bad "version-1 refusal says: $out"

[ $fail -eq 0 ] && echo "eval_sigma: OK"
exit $fail
