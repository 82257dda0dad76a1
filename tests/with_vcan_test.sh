#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The vcan harness itself, on its QEMU path whatever this host's default is: `GRIPFORCE_VCAN=qemu
# tools/with-vcan CMD` gives CMD a working vcan0 (cansend -> candump), runs it once, keeps its stdout and
# stderr apart, and returns its exit status, 0 and non-0 alike; bad settings fail with 2.
#   tests/with_vcan_test.sh SOURCE_DIR
set -uo pipefail
src=$1
wv=$src/tools/with-vcan
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
check() { # check WHAT CONDITION...
  local what=$1
  shift
  if "$@"; then echo "ok: $what"; else echo "FAIL: $what"; fail=1; fi
}

# A smoke test inside the guest: one frame from cansend reaches candump; each run appends one line to runs.
cat >"$work/smoke.sh" <<SMOKE
#!/bin/sh
echo run >>"$work/runs"
candump -n 1 vcan0 >"$work/dump" &
sleep 1
cansend vcan0 123#DEADBEEF
wait
cat "$work/dump"
echo "to stderr" >&2
exit "\$1"
SMOKE
chmod +x "$work/smoke.sh"

for status in 0 7; do
  : >"$work/runs"
  GRIPFORCE_VCAN=qemu "$wv" "$work/smoke.sh" "$status" >"$work/out" 2>"$work/err"
  rc=$?
  check "exit status $status returned (got $rc)" [ "$rc" -eq "$status" ]
  check "CMD ran once (status $status)" [ "$(wc -l <"$work/runs")" -eq 1 ]
  check "cansend's frame reached candump on vcan0 (status $status)" grep -q "vcan0  123   \[4\]  DE AD BE EF" "$work/out"
  check "CMD's stderr on stderr only (status $status)" \
    bash -c "grep -q 'to stderr' '$work/err' && ! grep -q 'to stderr' '$work/out'"
  check "the QEMU path was taken and logged (status $status)" grep -q "with-vcan: path qemu:" "$work/err"
  if [ $fail -ne 0 ]; then
    echo "--- stdout"; cat "$work/out"; echo "--- stderr"; cat "$work/err"
  fi
done

GRIPFORCE_VCAN=bogus "$wv" true 2>"$work/err"
rc=$?
check "GRIPFORCE_VCAN=bogus fails with 2 (got $rc)" [ "$rc" -eq 2 ]
GRIPFORCE_VCAN=qemu GRIPFORCE_VCAN_ACCEL=bogus "$wv" true 2>"$work/err"
rc=$?
check "GRIPFORCE_VCAN_ACCEL=bogus fails with 2 (got $rc)" [ "$rc" -eq 2 ]
which=$("$wv" --which 2>"$work/err")
check "--which names a path ('$which')" bash -c "[[ '$which' =~ ^(host|uml|qemu\ (kvm|tcg))$ ]]"
echo "this host's default: $which ($(sed 's/^with-vcan: //' "$work/err" | tail -n 1))"
exit $fail
