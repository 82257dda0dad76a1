#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# gripforced I/O latency against a raw-socket echo (the I/O floor), in the same run (docs/performance.md).
#   tests/bench/latency_bench.sh [--cycles N (10000)] [--period-us P (8000)] [--build-dir DIR] [--keep]
# Simulates N cycles (gripforce sim), paces them to one cycle per P us (gripforce retime --motor-only), then
# inside tools/with-vcan runs, one after the other, can_echo and gripforced on vcan0. For each: the program
# starts, candump -L -d captures 0x110..0x113 and 0x210..0x211 with kernel timestamps, canplayer -I replays
# the paced log, and latency_analyse.py reports per-cycle latency (last motor frame -> second force frame):
# p50, p99, p99.9, max and every missing cycle. A benchmark, not a test: it exits non-zero only if a step
# fails. Needs build targets gripforce, gripforced, can_echo and the model of ctest -R daemon_test_data.
set -euo pipefail

root=$(cd "$(dirname "$0")/../.." && pwd)
cycles=10000
period_us=8000
build=$root/build/default
keep=0
inside=""
while [ $# -gt 0 ]; do
  case $1 in
    --cycles) cycles=$2; shift 2 ;;
    --period-us) period_us=$2; shift 2 ;;
    --build-dir) build=$(cd "$2" && pwd); shift 2 ;;
    --keep) keep=1; shift ;;
    --inside) inside=$2; shift 2 ;;  # internal: the part that runs inside tools/with-vcan
    -h|--help) sed -n '3,10p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "latency_bench: unknown argument '$1' (see --help)" >&2; exit 2 ;;
  esac
done

# --- inside tools/with-vcan -------------------------------------------------------------------------------------
if [ -n "$inside" ]; then
  work=$inside
  cd "$work"
  echo "${GRIPFORCE_VCAN_PATH:-host} ${GRIPFORCE_VCAN_ACCEL:-}" >"$work/vcan-path"
  # Starts "$@" in the background with stderr to $1.err; waits until that file contains $2.
  start() {
    local name=$1 ready=$2
    shift 2
    "$@" 2>"$work/$name.err" >"$work/$name.out" &
    echo $! >"$work/$name.pid"
    for _ in $(seq 600); do
      grep -q -- "$ready" "$work/$name.err" 2>/dev/null && return 0
      kill -0 "$(cat "$work/$name.pid")" 2>/dev/null || { cat "$work/$name.err" >&2; return 1; }
      sleep 0.1
    done
    echo "latency_bench: $name not ready after 60 s" >&2
    return 1
  }
  for prog in echo gripforced; do
    echo "== $prog: $(uptime)" | tee -a "$work/uptime.txt"
    if [ $prog = echo ]; then
      start echo "answering on vcan0" "$work/can_echo" --interface vcan0
    else
      start gripforced " on vcan0: " "$work/gripforced" --config "$work/gripforced.toml"
    fi
    # candump may lag seconds behind in a guest (its queue holds the frames, stamped on arrival): it is not
    # killed but ends by itself after 3 s without a frame (-T), so it writes out everything it received.
    candump -L -d -T 3000 -r 8388608 vcan0,110:7FC,210:7FE >"$work/$prog.capture" 2>"$work/candump-$prog.err" &
    dump=$!
    sleep 1  # candump binds
    t0=$(date +%s.%N)
    canplayer -I "$work/paced.log"
    t1=$(date +%s.%N)
    wait $dump || { echo "latency_bench: candump failed: $(cat "$work/candump-$prog.err")" >&2; exit 1; }
    kill -TERM "$(cat "$work/$prog.pid")"
    wait "$(cat "$work/$prog.pid")" || echo "latency_bench: $prog exited with status $?" >&2
    echo "== $prog: replay of $cycles cycles took $(echo "$t1 - $t0" | bc) s (nominal $(echo "$cycles * $period_us / 1000000" | bc -l | cut -c1-6) s)" |
      tee -a "$work/uptime.txt"
    tail -n 4 "$work/$prog.err" | sed "s/^/   $prog: /"
  done
  exit 0
fi

# --- on the host ------------------------------------------------------------------------------------------------
for f in "$build/tools/gripforce" "$build/daemon/gripforced" "$build/tests/can_echo" \
  "$build/test-data/daemon/gp2.gpm"; do
  [ -e "$f" ] || { echo "latency_bench: missing $f (build gripforce gripforced can_echo; ctest -R daemon_test_data)" >&2; exit 2; }
done
work=$(mktemp -d "${TMPDIR:-/tmp}/latency_bench.XXXXXX")
[ $keep -eq 1 ] || trap 'rm -rf "$work"' EXIT
# The daemon test's configuration, at the paced period. dump_on_fault = false: in a guest, writing the flight
# recorder to the host file system after an overrun takes the one CPU away from the loop and causes more.
# Copies: a rebuild during the run must not change the programs under test.
cp "$build/daemon/gripforced" "$build/tests/can_echo" "$build/test-data/daemon/gp2.gpm" "$work/"
duration_s=$(echo "$cycles / 1000" | bc -l)
"$build/tools/gripforce" sim --duration-s "$duration_s" -o "$work/sim.log" >/dev/null
"$build/tools/gripforce" retime "$work/sim.log" --motor-only --period-us "$period_us" -o "$work/paced.log"
cat >"$work/gripforced.toml" <<EOF
[can]
interface = "vcan0"
[estimator]
kind = "gp2"
model_path = "$work/gp2.gpm"
[loop]
control_period_us = $period_us
[realtime]
priority = 0
[statistics]
summary_rate_hz = 0
[recorder]
directory = "$work/recorder"
dump_on_fault = false
EOF
echo "latency_bench: $cycles cycles at $period_us us, work dir $work, host: $(uptime)"
"$root/tools/with-vcan" "$0" --cycles "$cycles" --period-us "$period_us" --inside "$work"
/usr/bin/python3 "$root/tests/bench/latency_analyse.py" --cycles "$cycles" \
  echo="$work/echo.capture" gripforced="$work/gripforced.capture"
grep -h "compute_us\|latency_us n=\|statistics: cycles=" "$work/gripforced.err" | sed 's/^/gripforced: /'
grep -h "can_echo: cycles" "$work/echo.err" | sed 's/^/echo: /'
# What a guest cannot measure is said, not reported as the daemon's latency (docs/testing.md, docs/performance.md).
case $(cat "$work/vcan-path") in
  host*) ;;
  "qemu kvm") echo "note: measured in a QEMU/KVM guest: virtualised timers and scheduling; compare the ratio to the echo only" ;;
  qemu*) echo "note: measured in a QEMU/TCG guest, where every instruction is emulated (compute ~100x slower than" \
    "natively): these figures are ratios to the echo in the same guest, not the daemon's latency on a robot" ;;
  uml*) echo "note: measured in User-Mode Linux (one CPU, slow system calls): these figures are ratios to the echo" \
    "in the same guest, not the daemon's latency on a robot" ;;
esac
