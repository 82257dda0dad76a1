#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# systemd/gripforced.service: `systemd-analyze verify` passes (with ExecStart pointed at the built daemon, which
# verify requires to exist) and the settings the daemon relies on are present (docs/daemon.md).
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
  'RestrictAddressFamilies=AF_CAN AF_UNIX AF_NETLINK' 'CapabilityBoundingSet=CAP_SYS_NICE CAP_IPC_LOCK'; do
  if ! grep -q "^$want" "$unit"; then echo "FAIL: $unit lacks '$want'"; fail=1; fi
done
if grep -q '^PrivateNetwork=yes' "$unit"; then echo "FAIL: PrivateNetwork would hide the CAN interface"; fail=1; fi
if grep -v '^#' "$unit" | grep -q 'CAP_NET_ADMIN'; then echo "FAIL: CAP_NET_ADMIN is not needed (docs/daemon.md)"; fail=1; fi
[ $fail -eq 0 ] && echo "systemd unit: verify clean, required settings present"
exit $fail
