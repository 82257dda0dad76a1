#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# systemd/gripforced.service: `systemd-analyze verify` passes (with ExecStart pointed at the built daemon, which
# verify requires to exist), the settings the daemon relies on and the hardening are present (docs/daemon.md),
# and `systemd-analyze security` rates its exposure below 2.0 (it was 3.7 before the hardening).
#   tests/systemd_unit_test.sh SOURCE_DIR GRIPFORCED_BINARY
set -euo pipefail
src=$1
bin=$2
unit=$src/systemd/gripforced.service
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
sed "s|/usr/sbin/gripforced|$bin|" "$unit" >"$work/gripforced.service"
fail=0
if ! out=$(systemd-analyze verify "$work/gripforced.service" 2>&1); then
  echo "FAIL: systemd-analyze verify:"; echo "$out"; fail=1
elif [ -n "$out" ]; then
  echo "FAIL: systemd-analyze verify warned:"; echo "$out"; fail=1
fi
for want in 'Type=notify' 'WatchdogSec=' 'Restart=on-failure' 'LimitMEMLOCK=infinity' 'LimitRTPRIO=' \
  'CPUAffinity=' 'NoNewPrivileges=yes' 'ProtectSystem=strict' \
  'RestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK' 'CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK' \
  'SystemCallFilter=@system-service' 'SystemCallFilter=~@privileged' 'SystemCallArchitectures=native' \
  'ProtectClock=yes' 'ProtectKernelLogs=yes' 'ProtectProc=invisible' 'ProcSubset=pid' 'PrivateMounts=yes' \
  'UMask=0077' 'IPAddressDeny=any'; do
  if ! grep -q "^$want" "$unit"; then echo "FAIL: $unit lacks '$want'"; fail=1; fi
done
if grep -q '^PrivateNetwork=yes' "$unit"; then echo "FAIL: PrivateNetwork would hide the CAN interface"; fail=1; fi
if grep -v '^#' "$unit" | grep -q 'CAP_NET_ADMIN'; then echo "FAIL: CAP_NET_ADMIN is not needed (docs/daemon.md)"; fail=1; fi
# The filter must keep what the real-time set-up calls (daemon/realtime.cpp): mlockall, sched_setscheduler
# (pthread_setschedparam), sched_setaffinity (pthread_setaffinity_np), prctl.
# expand @GROUP: its system calls, nested groups expanded.
expand() {
  local item
  for item in $(systemd-analyze syscall-filter --no-pager "$1" | grep -v '^ *#' | tail -n +2); do
    if [[ $item == @* ]]; then expand "$item"; else echo "$item"; fi
  done
}
allowed=$(comm -23 <(expand @system-service | sort -u) <(expand @privileged | sort -u))
for call in mlockall sched_setscheduler sched_setaffinity prctl epoll_pwait2 recvmmsg sendmmsg getsockopt; do
  if ! grep -qx "$call" <<<"$allowed"; then echo "FAIL: SystemCallFilter denies $call"; fail=1; fi
done
score=$(systemd-analyze security --offline=yes "$work/gripforced.service" 2>&1 |
  sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
if [ -z "$score" ]; then
  echo "FAIL: no exposure level from systemd-analyze security"; fail=1
elif ! awk -v s="$score" 'BEGIN { exit !(s < 2.0) }'; then
  echo "FAIL: systemd-analyze security exposure $score, want < 2.0"; fail=1
fi
[ $fail -eq 0 ] && echo "systemd unit: verify clean, required settings present, exposure $score"
exit $fail
