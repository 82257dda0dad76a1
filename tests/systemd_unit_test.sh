#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The systemd units as configured into the build tree (systemd/*.service.in, paths substituted by CMakeLists.txt):
# gripforced.service and the per-interface template gripforced@.service (checked as the instance
# gripforced@vcan0.service). For each: `systemd-analyze verify` passes (with ExecStart pointed at the built daemon,
# which verify requires to exist), the settings the daemon relies on and the hardening are present
# (docs/daemon.md), and `systemd-analyze security` rates its exposure at most 1.4 (3.7 before the hardening).
# The template: bound to its interface's device, --interface %i, its own config and state directory, and
# otherwise the same settings as the plain unit, line for line.
#   tests/systemd_unit_test.sh BINARY_DIR GRIPFORCED_BINARY
set -euo pipefail
bindir=$1
bin=$2
plain=$bindir/systemd/gripforced.service
template=$bindir/systemd/gripforced@.service
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
for f in "$plain" "$template"; do
  [ -f "$f" ] || { echo "FAIL: $f missing (configure_file in CMakeLists.txt)"; exit 1; }
  if grep -q '@[A-Z_]*@' "$f"; then echo "FAIL: $f has unsubstituted @VARIABLES@"; fail=1; fi
done
sbindir=$(sed -n 's|^ExecStart=\(/[^ ]*\)/gripforced .*|\1|p' "$plain")
[ -n "$sbindir" ] || { echo "FAIL: no absolute ExecStart=.../gripforced in $plain"; exit 1; }
sed "s|^ExecStart=$sbindir/gripforced|ExecStart=$bin|" "$plain" >"$work/gripforced.service"
sed "s|^ExecStart=$sbindir/gripforced|ExecStart=$bin|" "$template" >"$work/gripforced@vcan0.service"

# expand @GROUP: its system calls, nested groups expanded.
expand() {
  local item
  for item in $(systemd-analyze syscall-filter --no-pager "$1" | grep -v '^ *#' | tail -n +2); do
    if [[ $item == @* ]]; then expand "$item"; else echo "$item"; fi
  done
}
allowed=$(comm -23 <(expand @system-service | sort -u) <(expand @privileged | sort -u))

scores=""
for unit in "$work/gripforced.service" "$work/gripforced@vcan0.service"; do
  name=$(basename "$unit")
  # Documentation=man:gripforced(8): verify looks the page up; the build tree has it (build/<preset>/man).
  if ! out=$(MANPATH=$bindir/man systemd-analyze verify "$unit" 2>&1); then
    echo "FAIL: systemd-analyze verify $name:"; echo "$out"; fail=1
  elif [ -n "$out" ]; then
    echo "FAIL: systemd-analyze verify $name warned:"; echo "$out"; fail=1
  fi
  for want in 'Type=notify' 'WatchdogSec=' 'Restart=on-failure' 'StartLimitIntervalSec=0' 'LimitMEMLOCK=infinity' \
    'LimitRTPRIO=' 'CPUAffinity=' 'NoNewPrivileges=yes' 'ProtectSystem=strict' 'User=gripforce' \
    'RestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK' 'CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK' \
    'SystemCallFilter=@system-service' 'SystemCallFilter=~@privileged' 'SystemCallArchitectures=native' \
    'ProtectClock=yes' 'ProtectKernelLogs=yes' 'ProtectProc=invisible' 'ProcSubset=pid' 'PrivateMounts=yes' \
    'UMask=0077' 'IPAddressDeny=any' 'RemoveIPC=yes' 'RestrictSUIDSGID=yes' 'StateDirectoryMode=0700'; do
    if ! grep -q "^$want" "$unit"; then echo "FAIL: $name lacks '$want'"; fail=1; fi
  done
  if grep -q '^PrivateNetwork=yes' "$unit"; then
    echo "FAIL: $name: PrivateNetwork would hide the CAN interface"; fail=1
  fi
  if grep -v '^#' "$unit" | grep -q 'CAP_NET_ADMIN'; then
    echo "FAIL: $name: CAP_NET_ADMIN is not needed (docs/daemon.md)"; fail=1
  fi
  # DynamicUser makes the state directory a symlink, which the flight recorder refuses (O_NOFOLLOW).
  if grep -q '^DynamicUser=yes' "$unit"; then echo "FAIL: $name: DynamicUser=yes (symlinked StateDirectory)"; fail=1; fi
  # The filter must keep what the real-time set-up calls (daemon/realtime.cpp): mlockall, sched_setscheduler
  # (pthread_setschedparam), sched_setaffinity (pthread_setaffinity_np), prctl.
  for call in mlockall sched_setscheduler sched_setaffinity prctl epoll_pwait2 recvmmsg sendmmsg getsockopt timerfd_settime; do
    if ! grep -qx "$call" <<<"$allowed"; then echo "FAIL: SystemCallFilter denies $call"; fail=1; fi
  done
  score=$(systemd-analyze security --offline=yes "$unit" 2>&1 |
    sed -n 's/.*Overall exposure level for [^:]*: \([0-9.]*\).*/\1/p')
  if [ -z "$score" ]; then
    echo "FAIL: $name: no exposure level from systemd-analyze security"; fail=1
  elif ! awk -v s="$score" 'BEGIN { exit !(s <= 1.4) }'; then
    echo "FAIL: $name: systemd-analyze security exposure $score, want <= 1.4"; fail=1
  fi
  scores="$scores $name $score"
done

# The template: its device, its interface, its config and state directory.
t=$work/gripforced@vcan0.service
for want in 'BindsTo=sys-subsystem-net-devices-%i.device' 'After=sys-subsystem-net-devices-%i.device' \
  'WantedBy=sys-subsystem-net-devices-%i.device' 'StateDirectory=gripforced/%i'; do
  if ! grep -qx "$want" "$t"; then echo "FAIL: gripforced@.service lacks '$want'"; fail=1; fi
done
if ! grep -q '^ExecStart=.* --config /.*/%i\.toml --interface %i$' "$t"; then
  echo "FAIL: gripforced@.service: ExecStart without --config .../%i.toml --interface %i"; fail=1
fi
# Every other setting is the plain unit's (one place to harden: a setting added to one must be added to both).
differs='^(Description|ExecStart|StateDirectory|BindsTo|After|WantedBy)='
settings() { grep -E '^[A-Za-z]+=' "$1" | grep -Ev "$differs" || true; }
if ! d=$(diff <(settings "$work/gripforced.service") <(settings "$t")); then
  echo "FAIL: gripforced@.service and gripforced.service differ beyond the instance settings:"; echo "$d"; fail=1
fi
if ! grep -qx 'WantedBy=multi-user.target' "$work/gripforced.service"; then
  echo "FAIL: gripforced.service not WantedBy=multi-user.target"; fail=1
fi
[ $fail -eq 0 ] &&
  echo "systemd units: verify clean, required settings present, template bound to its device; exposure:$scores"
exit $fail
