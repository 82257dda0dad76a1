#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce predict` reads what a drive can report: a subnormal input (strtod's ERANGE underflow) is a number
# and is predicted; an overflowing or non-numeric one is refused with exit 2 and the line and column named.
# A first line is a header only if it names the documented columns; any other line that does not parse,
# the first included, is an error (it was once taken for a header: nothing printed, exit 0).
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
  err=$(printf '0.1,0.01,0.1,0.01\n%s\n' "$row" | "$gripforce" predict "$work/m.gpm" 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "'$row': exit $rc, want 2"
  case $err in *"stdin:2:"*"expected 4 comma-separated finite numbers"*) ;; *) bad "'$row': message: $err" ;; esac
done

# A bad first line is an error naming line 1 and the column of the bad field, not a header.
err=$(printf '0.3,abc,0.2,-0.02\n0.1,0.01,0.1,0.01\n' | "$gripforce" predict "$work/m.gpm" 2>&1 >"$work/out")
rc=$?
[ "$rc" -eq 2 ] || bad "bad first line: exit $rc, want 2"
case $err in *"stdin:1:5: field 2: 'abc' is not a finite number"*) ;; *) bad "bad first line: message: $err" ;; esac
# Letters that are not the documented names are no header either.
for header in 'a,b,c,d' 'q_m_left,tau_left,q_m_right' 'q_m_left,tau_left,q_m_right,tau_right,q_wrist' \
  'tau_left,q_m_left,q_m_right,tau_right'; do
  err=$(printf '%s\n0.1,0.01,0.1,0.01\n' "$header" | "$gripforce" predict "$work/m.gpm" 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "header '$header': exit $rc, want 2"
  case $err in *"stdin:1:1: field 1:"*) ;; *) bad "header '$header': message: $err" ;; esac
done
# The documented header (blanks around names allowed) is skipped; the row after it is predicted.
out=$(printf 'q_m_left, tau_left ,q_m_right,tau_right\r\n0.1,0.01,0.1,0.01\n' | "$gripforce" predict "$work/m.gpm")
rc=$?
[ "$rc" -eq 0 ] && [ "$(printf '%s\n' "$out" | wc -l)" -eq 1 ] || bad "documented header: exit $rc, out: $out"
# Only the first line may be a header.
printf '0.1,0.01,0.1,0.01\nq_m_left,tau_left,q_m_right,tau_right\n' | "$gripforce" predict "$work/m.gpm" \
  >/dev/null 2>&1
[ $? -eq 2 ] || bad "a header on line 2 was accepted"
# A model with the wrist column: its header names q_wrist last (and a 5-column row is what it reads).
trainModel "$work/w.gpm" --coupling fit --max-points 50
out=$(printf 'q_m_left,tau_left,q_m_right,tau_right,q_wrist\n0.3,0.1,0.2,-0.02,0\n' |
  "$gripforce" predict "$work/w.gpm")
[ $? -eq 0 ] && [ -n "$out" ] || bad "wrist model with its header: $out"
printf '0.3,abc,0.2,-0.02,0\n' | "$gripforce" predict "$work/w.gpm" >"$work/out" 2>/dev/null
rc=$?
[ "$rc" -eq 2 ] && [ ! -s "$work/out" ] || bad "the issue's example: exit $rc, want 2 and no output"
# Every variance mode gives the same means; grid's σ is within 1 % of σ_n of the exact one (here a loose
# 1e-2 N check of the printed values; the bound itself is tests/gp_test.cpp's); a mode name not known is exit 2.
rows='0.1,0.01,0.1,0.01\n0.3,-0.02,0.2,0.03\n'
exact=$(printf "$rows" | "$gripforce" predict "$work/m.gpm" --variance exact 2>&1) || bad "--variance exact: $exact"
for mode in float32 grid; do
  got=$(printf "$rows" | "$gripforce" predict "$work/m.gpm" --variance "$mode" 2>&1) || bad "--variance $mode: $got"
  paste -d, <(printf '%s\n' "$exact") <(printf '%s\n' "$got") | awk -F, -v m="$mode" '
    { for (c = 1; c <= 4; c += 2) if ($c != $(c + 4)) { print m ": mean differs: " $0; bad = 1 }
      for (c = 2; c <= 4; c += 2) { d = $c - $(c + 4); if (d < 0) d = -d; if (d > 1e-2) { print m ": sigma: " $0; bad = 1 } } }
    END { exit bad }' || bad "--variance $mode differs from exact"
done
"$gripforce" predict "$work/m.gpm" --variance float64 </dev/null >/dev/null 2>&1
[ $? -eq 2 ] || bad "--variance float64: want exit 2"
# A model with a rest input takes the same four columns: the rest input is computed from the rows in order.
trainModel "$work/rest.gpm" --coupling none --rest-input=play:0.002 --max-points 50
out=$(printf '0.1,0.01,0.1,0.01\n0.3,0.01,0.3,0.01\n0.2,0.0,0.2,0.0\n' | "$gripforce" predict "$work/rest.gpm" 2>&1)
rc=$?
[ "$rc" -eq 0 ] || bad "rest input model: exit $rc: $out"
[ "$(printf '%s\n' "$out" | grep -c '^[-0-9.e+]*,[-0-9.e+]*,[-0-9.e+]*,[-0-9.e+]*$')" -eq 3 ] ||
  bad "rest input model: want 3 prediction rows, got: $out"

finish "predict inputs"
