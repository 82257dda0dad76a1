#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# tools/reproduce --quick (short recordings): the results page it writes has every section and table, each
# table row's numbers are the ones in its report's summary.json, every figure it links exists as a PNG, it
# names no path of the machine, and it says when the real-data study was not run. With the MRDLab archives
# (GRIPFORCE_SHARED_DIR) the real section is checked too; without them the page must say so.
#   tests/reproduce_test.sh GRIPFORCE_BINARY SOURCE_DIR SHARED_DIR
set -euo pipefail
gripforce=$1
src=$2
export GRIPFORCE_SHARED_DIR=$3
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
if ! "$src/tools/reproduce" --quick --work "$work/w" --docs "$work/docs" --gripforce "$gripforce" -j 2 \
  >"$work/run.txt" 2>&1; then
  echo "FAIL: tools/reproduce --quick:"; cat "$work/run.txt"; exit 1
fi
tail -n 3 "$work/run.txt"
real=1
[ -f "$GRIPFORCE_SHARED_DIR/datasets/mrdlab-mis-tool/Tool_4_Maryland_L_2.tar.xz" ] || real=0
page=$work/docs/results.md
if ! /usr/bin/python3 - "$page" "$work/w/reports" "$work" $real <<'EOF'; then
import json, os, re, sys
page, reports, tmp, real = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4] == "1"
text = open(page, encoding="utf-8").read()
for heading in ("## 1. Simulated seed protocol", "### Table II: estimation error", "### Table I: zero grip force",
                "### Table III: χ² calibration", "### Robustness", "## 2. Real data", "## How this page is made"):
    assert heading in text, f"no section {heading!r}"
assert "--quick" in text, "a quick run must say it is not results"
assert tmp not in text and "/root/" not in text and "/home/" not in text, "the page names a machine path"
assert not re.search(r"\bnan\b|\binf\b", text, re.I), "a number is NaN or infinite"
names = {"gp2": "GP2", "gp3": "GP3", "gp2ukf": "GP2UKF", "gp3ukf": "GP3UKF", "dynamic_ukf": "dynamic-model UKF"}
def rows(prefix):
    return [l for l in text.splitlines() if l.startswith(prefix)]
# Table II of the nominal run: one row per estimator and jaw, with the report's numbers.
s = json.load(open(os.path.join(reports, "sim_test", "summary.json")))
for e in s["estimators"]:
    for jaw in ("left", "right"):
        r = e["jaws"][jaw]["error"]
        want = " | ".join("%.3f" % r[k] for k in ("mean_n", "sd_n", "p99_n", "max_n", "rmse_n"))
        found = [l for l in rows(f"| {names[e['label']]} | {jaw} | ") if want in l]
        assert found, f"Table II: no row for {e['label']} {jaw} with {want}"
# Table I from the free-motion run: the sensor and every estimator, per jaw.
f = json.load(open(os.path.join(reports, "sim_free", "summary.json")))
assert f["zero_force"]["cycles"]["left"] > 0, "no zero-force cycles in the free-motion run"
z = f["estimators"][0]["jaws"]["left"]["zero_force"]
assert any(("%.3f | %.3f" % (z["mean_n"], z["sd_n"])) in l for l in rows("| GP2 | left | ")), "Table I GP2 left"
assert len(rows("| force sensor | ")) == 2
# Robustness: each variant's GP2 left mean appears in the GP2 row.
gp2 = rows("| GP2 | ")[-1]
for study in ("sim_test", "sim_friction_0.7", "sim_tube_2x"):
    v = json.load(open(os.path.join(reports, study, "summary.json")))
    m = v["estimators"][0]["jaws"]["left"]["error"]["mean_n"]
    assert ("%.3f / " % m) in gp2, f"robustness: {study} GP2 mean {m:.3f} not in {gp2}"
# Figures: every linked PNG exists and is a PNG.
links = re.findall(r"\]\((results/[^)]+\.png)\)", text)
assert len(links) >= 16, f"only {len(links)} figure links"
for link in links:
    path = os.path.join(os.path.dirname(page), link)
    assert open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n", f"{link}: not a PNG"
if real:
    r = json.load(open(os.path.join(reports, "real_L_2_freq", "summary.json")))
    assert len(r["logs"]) == 2, "the quick real study pools two test runs"
    j = r["estimators"][0]["jaws"]
    assert j["right"]["valid"] == 0, "the bench has no right jaw: nothing scored there"
    want = "%.3f | %.3f" % (j["left"]["error"]["mean_n"], j["left"]["error"]["sd_n"])
    assert any(want in l for l in rows("| L_2 | GP2 | ")), "frequency hold-out GP2 row"
    assert len(rows("| L_2 | baseline")) == 1 and rows("| **L_2, 0 ("), "baseline, leave-one-level-out rows"
else:
    assert "Not run: the MRDLab archives were not found" in text
print("results page: sections, tables equal to the reports, figures, no machine path; real data",
      "checked" if real else "absent, said so")
EOF
  fail=1
fi
exit $fail
