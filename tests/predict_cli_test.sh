#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce predict` reads what a drive can report: a subnormal input (strtod's ERANGE underflow) is a number
# and is predicted; an overflowing or non-numeric one is refused with exit 2 and the line named.
#   tests/predict_cli_test.sh GRIPFORCE_BINARY
set -uo pipefail
# shellcheck source=tests/support/cli_test.sh
. "$(dirname "$0")/support/cli_test.sh"
# No coupling compensation, no wrist input: four columns, q_m and tau per jaw.
trainModel "$work/m.gpm" --coupling none --max-points 50

out=$(printf '4.9e-324,1e-310,-2.2e-308,0.01\n0.1,0.01,0.1,0.01\n' | "$gripforce" predict "$work/m.gpm" 2>&1)
rc=$?
[ "$rc" -eq 0 ] || bad "subnormal inputs: exit $rc: $out"
[ "$(printf '%s\n' "$out" | grep -c '^[-0-9.e+]*,[-0-9.e+]*,[-0-9.e+]*,[-0-9.e+]*$')" -eq 2 ] ||
  bad "subnormal inputs: want 2 prediction rows, got: $out"

for row in '1e400,0,0,0' 'abc,0,0,0' '0,0,0'; do
  # (after a first row: a first line with letters is taken for a header)
  err=$(printf '0.1,0.01,0.1,0.01\n%s\n' "$row" | "$gripforce" predict "$work/m.gpm" 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "'$row': exit $rc, want 2"
  case $err in *"stdin:2: expected 4 comma-separated finite numbers"*) ;; *) bad "'$row': message: $err" ;; esac
done
finish "predict inputs"
