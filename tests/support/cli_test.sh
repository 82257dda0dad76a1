# SPDX-License-Identifier: MIT
# Sourced by the CLI shell tests (tests/*_cli_test.sh, tests/cli_output_files_test.sh) with the gripforce binary
# as $1: a work directory removed on exit, bad() to record a failure, finish() to report, a 2 s simulated
# recording $work/in.log and trainModel to train a small GP2 on it.
gripforce=$1
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
bad() { echo "FAIL: $*"; fail=1; }
finish() {
  [ "$fail" -eq 0 ] && echo "PASS: $1"
  exit "$fail"
}
"$gripforce" sim --duration-s 2 --seed 3 -o "$work/in.log" >/dev/null || { echo "FAIL: sim setup"; exit 1; }
# trainModel OUT [train options...]: paper hyperparameters (fast, deterministic).
trainModel() {
  local out=$1
  shift
  "$gripforce" train "$work/in.log" --estimator gp2 --hyper paper -q -o "$out" "$@" >/dev/null ||
    { echo "FAIL: train setup"; exit 1; }
}
