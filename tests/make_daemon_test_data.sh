#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Fixture for the daemon tests: a short simulated recording and a GP2 model trained on another one.
#   tests/make_daemon_test_data.sh GRIPFORCE_BINARY OUT_DIR
set -euo pipefail
gripforce=$1
out=$2
mkdir -p "$out"
"$gripforce" sim --scenario grip --duration-s 20 --seed 11 -o "$out/train.log" >/dev/null
"$gripforce" sim --scenario grip --duration-s 2 --seed 12 -o "$out/replay.log" >/dev/null
# Paper hyperparameters: fast and deterministic; accuracy is not what these tests check.
"$gripforce" train "$out/train.log" --estimator gp2 --hyper paper --max-points 200 -q -o "$out/gp2.gpm" >/dev/null
"$gripforce" train "$out/train.log" --estimator gp2 --hyper paper --max-points 150 -q -o "$out/gp2_other.gpm" >/dev/null
echo "daemon test data in $out"
