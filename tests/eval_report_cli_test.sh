#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce eval --out DIR`: the evaluation report of five estimators over one simulated log. Checks the
# report's structure (report.md sections, summary.json keys and values, predictions.csv header and one row per
# cycle, PNG figures), that its Table II equals the single-estimator table, that a late capture (--forces) in
# the report equals the offline columns on the cycles it holds, and that a non-empty --out, ambiguous or
# missing models and a log without truth are refused.
#   tests/eval_report_cli_test.sh GRIPFORCE_BINARY
set -euo pipefail
gripforce=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
py=/usr/bin/python3
"$gripforce" sim --duration-s 12 --seed 5 -o "$work/train.log" >/dev/null
"$gripforce" sim --duration-s 4 --seed 1 -o "$work/test.log" >/dev/null
"$gripforce" train "$work/train.log" --estimator gp2 --hyper paper --max-points 150 -q -o "$work/gp2.gpm" >/dev/null
"$gripforce" train "$work/train.log" --estimator gp3 --hyper paper --max-points 150 -q -o "$work/gp3.gpm" >/dev/null
fail=0
cycles=4000
all=gp2,gp3,gp2ukf,gp3ukf,dynamic_ukf

if ! "$gripforce" eval "$work/test.log" --estimator $all -m "$work/gp2.gpm" -m "$work/gp3.gpm" --out "$work/r" \
  >"$work/r.txt" 2>"$work/r.err"; then
  echo "FAIL: eval --out exited non-zero:"; cat "$work/r.txt" "$work/r.err"; exit 1
fi
grep -q '^eval: \[5/5\] dynamic_ukf' "$work/r.err" || { echo "FAIL: no progress lines"; cat "$work/r.err"; fail=1; }
for section in '# gripforce evaluation report' '## Table I: zero grip force' '## Table II: estimation error' \
  '## Table III: χ² calibration' '## Figures' '## Files'; do
  grep -qxF -- "$section" "$work/r/report.md" || { echo "FAIL: report.md has no '$section'"; fail=1; }
done
grep -q 'SHA-256 `[0-9a-f]\{64\}`' "$work/r/report.md" || { echo "FAIL: report.md: no log digest"; fail=1; }
# summary.json: parses, names the five estimators in order with both jaws' tables, the digests, the command.
if ! "$py" - "$work/r/summary.json" "$work/gp2.gpm" $cycles <<'EOF'; then
import hashlib, json, math, sys
s = json.load(open(sys.argv[1]))
model_sha = hashlib.sha256(open(sys.argv[2], 'rb').read()).hexdigest()
cycles = int(sys.argv[3])
assert s['cycles'] == cycles, s['cycles']
assert len(s['logs']) == 1 and len(s['logs'][0]['sha256']) == 64 and s['logs'][0]['cycles'] == cycles and 'eval' in s['command'] and '--out' in s['command']
assert s['capture'] is None
assert s['flags'] == ['valid', 'stale', 'ood', 'clamped', 'degraded', 'overrun', 'inconsistent', 'uncalibrated'], s['flags']
labels = [e['label'] for e in s['estimators']]
assert labels == ['gp2', 'gp3', 'gp2ukf', 'gp3ukf', 'dynamic_ukf'], labels
assert s['estimators'][0]['model']['sha256'] == model_sha
assert s['estimators'][2]['model']['sha256'] == model_sha  # gp2ukf runs on the GP2 model
assert s['estimators'][4]['model'] is None
assert s['zero_force']['cycles']['left'] > 0 and s['zero_force']['sensor']['left']['count'] > 0
for e in s['estimators']:
    for jaw in ('left', 'right'):
        j = e['jaws'][jaw]
        assert j['outputs'] == cycles and j['valid'] == cycles, (e['label'], jaw, j)
        err = j['error']
        assert 0 <= err['mean_n'] <= err['p99_n'] <= err['max_n'] < 3, (e['label'], jaw, err)
        assert err['rmse_n'] >= err['mean_n'] and 0 <= err['within_3sigma'] <= 1
        assert 0 <= j['stale_share'] <= 1 and 0 <= j['ood_share'] <= 1
        assert 0 <= j['chi2']['distance'] <= 1 and j['chi2']['count'] == cycles, j['chi2']
        assert j['zero_force']['count'] == s['zero_force']['cycles'][jaw]
EOF
  echo "FAIL: summary.json"; fail=1
fi
# predictions.csv: one row per cycle, consecutive cycle indices, the named columns.
header=$(head -n 1 "$work/r/predictions.csv")
for col in cycle log time_s seq q_m2_rad tau_m3_nm truth_l_n sensor_r_n gp2_force_l_n gp2_sigma_l_n gp2_valid_l \
  gp2_stale_r gp2_ood_l gp3ukf_degraded_r dynamic_ukf_force_r_n dynamic_ukf_inconsistent_r; do
  echo "$header" | tr , '\n' | grep -qx "$col" || { echo "FAIL: predictions.csv has no column $col"; fail=1; }
done
if ! awk -F, -v n=$cycles 'NR > 1 { if ($1 != NR - 2) bad = 1; rows++ }
    END { exit (rows == n && !bad) ? 0 : 1 }' "$work/r/predictions.csv"; then
  echo "FAIL: predictions.csv: want $cycles rows with cycle 0..$((cycles - 1))"; fail=1
fi
# Table II in the report = the single-estimator table (the same scoring) for every estimator.
for e in gp2 gp3ukf dynamic_ukf; do
  model=()
  case $e in gp2*) model=(-m "$work/gp2.gpm") ;; gp3*) model=(-m "$work/gp3.gpm") ;; *) model=() ;; esac
  single=$("$gripforce" eval "$work/test.log" --estimator $e "${model[@]}" |
    awk '$1 == "left" || $1 == "right" { print $1, $5, $6, $7, $8, $9 }')
  in_report=$("$py" -c '
import json, sys
s = json.load(open(sys.argv[1]))
e = [x for x in s["estimators"] if x["label"] == sys.argv[2]][0]
for jaw in ("left", "right"):
    r = e["jaws"][jaw]["error"]
    print(jaw, *("%.3f" % r[k] for k in ("mean_n", "sd_n", "p99_n", "max_n", "rmse_n")))' "$work/r/summary.json" $e)
  [ "$single" = "$in_report" ] || { echo "FAIL: $e: report $in_report, single table $single"; fail=1; }
done
# Figures: one force figure per estimator, the error and χ² figures, all PNGs.
for f in force_gp2 force_gp3 force_gp2ukf force_gp3ukf force_dynamic_ukf error_vs_force chi2; do
  png="$work/r/figures/$f.png"
  if [ ! -s "$png" ] || [ "$(head -c 8 "$png" | od -An -tx1 | tr -d ' \n')" != 89504e470d0a1a0a ]; then
    echo "FAIL: $f.png missing or not a PNG"; fail=1
  fi
done

refused() {  # name, message expected, then the eval arguments
  local name=$1 message=$2
  shift 2
  local out rc=0
  out=$("$gripforce" eval "$@" 2>&1) || rc=$?
  if [ $rc -ne 2 ] || ! echo "$out" | grep -q -- "$message"; then
    echo "FAIL: $name: want exit 2 and '$message'; got exit $rc:"; echo "$out"; fail=1
  else
    echo "refused ($name): $(echo "$out" | grep -- "$message" | cut -c1-150)"
  fi
}
before=$(cd "$work/r" && sha256sum report.md predictions.csv)
refused "a non-empty --out" "not empty" "$work/test.log" -m "$work/gp2.gpm" --out "$work/r"
[ "$(cd "$work/r" && sha256sum report.md predictions.csv)" = "$before" ] || { echo "FAIL: --out overwritten"; fail=1; }
"$gripforce" eval "$work/test.log" -m "$work/gp2.gpm" --out "$work/r" --force >/dev/null 2>&1 ||
  { echo "FAIL: --force did not replace the report"; fail=1; }
refused "two models of one kind" "two gp2 models given" "$work/test.log" --estimator gp2,gp3 \
  -m "$work/gp2.gpm" -m "$work/gp2.gpm" -m "$work/gp3.gpm" --out "$work/x"
refused "no model of a kind" "needs a gp3 model" "$work/test.log" --estimator gp2,gp3ukf -m "$work/gp2.gpm" \
  --out "$work/x"
"$gripforce" retime "$work/test.log" --motor-only --period-us 1000 -o "$work/motor_only.log" >/dev/null
refused "no truth" "has no force-sensor frames (ID 0x300) and no truth CSV" "$work/motor_only.log" \
  --estimator gp2,dynamic_ukf -m "$work/gp2.gpm" --out "$work/x"
printf '[loop]\ncontrol_period_us = 8000\n' >"$work/paced.toml"   # the quickstart's daemon config once
refused "a config at another rate than the log" "its median cycle period is 1 ms but \\[loop\\] control_period_us = 8000" \
  "$work/test.log" --estimator gp3 -m "$work/gp3.gpm" -c "$work/paced.toml" --out "$work/x"
[ ! -e "$work/x" ] || { echo "FAIL: a refused run left $work/x"; fail=1; }

# --forces in the report: a capture starting 1000 cycles late, on another clock, is a column set of its own
# that equals the offline columns on the cycles it holds and is empty on the others.
"$gripforce" eval "$work/test.log" -m "$work/gp2.gpm" --write-forces "$work/forces.log" >/dev/null
tail -n +2001 "$work/forces.log" |
  awk '{ t = substr($1, 2, length($1) - 2); if (NR == 1) t0 = t; printf "(%.6f) %s %s\n", 900 + (t - t0) * 2, $2, $3 }' \
    >"$work/late.log"
if ! "$gripforce" eval "$work/test.log" --estimator gp2,dynamic_ukf -m "$work/gp2.gpm" --forces "$work/late.log" \
  --out "$work/c" >"$work/c.txt" 2>&1; then
  echo "FAIL: --forces --out exited non-zero:"; cat "$work/c.txt"; fail=1
else
  if ! "$py" - "$work/c/predictions.csv" "$work/c/summary.json" <<'EOF'; then
import csv, json, sys
rows = list(csv.DictReader(open(sys.argv[1])))
assert len(rows) == 4000, len(rows)
cols = [c[len('gp2_'):] for c in rows[0] if c.startswith('gp2_') and not c.startswith('gp2_capture')]
assert len(cols) == 20, cols
for r in rows:
    k = int(r['cycle'])
    for c in cols:
        cap = r['gp2_capture_' + c]
        if k < 1000:
            assert cap == '', (k, c, cap)
        else:
            assert cap == r['gp2_' + c], (k, c, cap, r['gp2_' + c])
s = json.load(open(sys.argv[2]))
assert s['capture']['alignment'].startswith('aligned to the offline gp2 replay'), s['capture']
cap = [e for e in s['estimators'] if e['label'] == 'gp2_capture'][0]
assert cap['source'].startswith('capture ') and cap['jaws']['left']['outputs'] == 3000, cap
EOF
    echo "FAIL: --forces in the report differs from the offline columns"; fail=1
  fi
  # Its Table II row = the capture's own table printed by the same run.
  table=$(awk '$1 == "left" || $1 == "right" { print $1, $2, $5, $8 }' "$work/c.txt")
  in_report=$("$py" -c '
import json, sys
s = json.load(open(sys.argv[1]))
e = [x for x in s["estimators"] if x["label"] == "gp2_capture"][0]
for jaw in ("left", "right"):
    j = e["jaws"][jaw]
    print(jaw, j["valid"], "%.3f" % j["error"]["mean_n"], "%.3f" % j["error"]["max_n"])' "$work/c/summary.json")
  [ "$table" = "$in_report" ] || { echo "FAIL: capture table $table, report $in_report"; fail=1; }
fi
# Several logs pooled: every table over all their cycles together, equal to the two single-log reports
# combined (counts add, the mean is the weighted mean, the max the larger), zero-force runs kept per log.
"$gripforce" sim --duration-s 2 --seed 3 -o "$work/test2.log" >/dev/null
for l in test test2; do
  "$gripforce" eval "$work/$l.log" --estimator gp2 -m "$work/gp2.gpm" --out "$work/one_$l" >/dev/null 2>&1 ||
    { echo "FAIL: eval $l.log --out"; fail=1; }
done
if ! "$gripforce" eval "$work/test.log" "$work/test2.log" --estimator gp2 -m "$work/gp2.gpm" \
  --out "$work/pooled" >/dev/null 2>&1; then
  echo "FAIL: eval of two logs pooled"; fail=1
elif ! "$py" - "$work/pooled" "$work/one_test" "$work/one_test2" <<'EOF'; then
import csv, json, sys
p, a, b = (json.load(open(d + "/summary.json")) for d in sys.argv[1:4])
assert [l["path"].split("/")[-1] for l in p["logs"]] == ["test.log", "test2.log"], p["logs"]
assert [l["cycles"] for l in p["logs"]] == [a["cycles"], b["cycles"]] and p["cycles"] == a["cycles"] + b["cycles"]
for jaw in ("left", "right"):
    x, y, z = (s["estimators"][0]["jaws"][jaw] for s in (p, a, b))
    assert x["valid"] == y["valid"] + z["valid"], jaw
    mean = (y["error"]["mean_n"] * y["valid"] + z["error"]["mean_n"] * z["valid"]) / x["valid"]
    assert abs(x["error"]["mean_n"] - mean) < 1e-4, (jaw, x["error"]["mean_n"], mean)
    assert x["error"]["max_n"] == max(y["error"]["max_n"], z["error"]["max_n"]), jaw
    assert p["zero_force"]["cycles"][jaw] == a["zero_force"]["cycles"][jaw] + b["zero_force"]["cycles"][jaw]
rows = list(csv.DictReader(open(sys.argv[1] + "/predictions.csv")))
logs = [int(r["log"]) for r in rows]
assert logs == [0] * a["cycles"] + [1] * b["cycles"]
t = [float(r["time_s"]) for r in rows]
assert all(t1 > t0 for t0, t1 in zip(t, t[1:])), "one timeline"
EOF
  echo "FAIL: pooled report is not the two single-log reports combined"; fail=1
fi
refused "one log twice" "are the same log" "$work/test.log" "$work/../$(basename "$work")/test.log" \
  -m "$work/gp2.gpm"
refused "--forces with several logs" "takes one LOG" "$work/test.log" "$work/test2.log" -m "$work/gp2.gpm" \
  --forces "$work/forces.log"

[ $fail -eq 0 ] && echo "eval report: structure, tables, predictions, figures, capture and refusals checked"
exit $fail
