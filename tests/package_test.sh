#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The Debian package: `cmake --build BINARY_DIR --target package` (CPack) makes gripforce_VERSION_ARCH.deb; it is
# unpacked into a scratch root with `dpkg -x` and checked: control fields (Depends only Debian run-time libraries
# and systemd, no -dev, compiler or test package; can-utils recommended), conffiles, maintainer scripts (the service
# is not enabled on install), every expected file and nothing else, the binaries run from the scratch root, the
# man pages are gzip'd man pages that render without warnings, the default config parses (--check-config with a
# model), the DBC is the source's, and `systemd-analyze verify` passes on the installed units.
#   tests/package_test.sh BINARY_DIR SOURCE_DIR VERSION MODEL.gpm
set -euo pipefail
bindir=$1
src=$2
version=$3
model=$4
arch=$(dpkg --print-architecture)
deb=$bindir/gripforce_${version}_${arch}.deb
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
fail=0
bad() { echo "FAIL: $*"; fail=1; }

rm -f "$deb"
if ! out=$(cmake --build "$bindir" --target package 2>&1); then
  echo "FAIL: cmake --build $bindir --target package:"; echo "$out"; exit 1
fi
[ -f "$deb" ] || { echo "FAIL: no $deb after the package target"; exit 1; }

# --- control -----------------------------------------------------------------------------------------------------
field() { dpkg-deb -f "$deb" "$1"; }
[ "$(field Package)" = gripforce ] || bad "Package: $(field Package)"
[ "$(field Version)" = "$version" ] || bad "Version: $(field Version), want $version"
[ "$(field Architecture)" = "$arch" ] || bad "Architecture: $(field Architecture)"
depends=$(field Depends)
echo "Depends: $depends"
echo "Recommends: $(field Recommends)"
for lib in libspdlog libfmt libsocketcan libtomlplusplus libnlopt libsystemd0 libstdc++6 libc6; do
  grep -q "$lib" <<<"$depends" || bad "Depends lacks $lib"
done
grep -Eq '(^|, )systemd(,|$)' <<<"$depends" || bad "Depends lacks systemd (the units, systemd-sysusers)"
# Every dependency is a run-time package: no -dev, compiler, build or test tool.
for pkg in $(tr ',|' '\n\n' <<<"$depends" | sed 's/(.*)//; s/ //g'); do
  case $pkg in
    *-dev | g++* | gcc* | cpp* | clang* | cmake | ninja-build | libgtest* | libgmock* | libbenchmark* | valgrind | \
      qemu* | user-mode-linux | busybox* | python3* | help2man | dpkg-dev)
      bad "Depends on a build or test package: $pkg" ;;
  esac
done
grep -q 'can-utils' <<<"$(field Recommends)" || bad "can-utils is not recommended"
dpkg-deb -e "$deb" "$work/control"
[ "$(cat "$work/control/conffiles")" = /etc/gripforce/gripforced.toml ] ||
  bad "conffiles: '$(cat "$work/control/conffiles" 2>/dev/null)', want /etc/gripforce/gripforced.toml"
for s in postinst prerm postrm; do
  [ -x "$work/control/$s" ] || bad "maintainer script $s missing or not executable"
  sh -n "$work/control/$s" || bad "$s: shell syntax"
done
grep -q 'systemd-sysusers .*gripforce.conf' "$work/control/postinst" || bad "postinst does not create the user"
if grep -Eq '^[^#]*(systemctl|deb-systemd-helper) .*enable' "$work/control/postinst"; then
  bad "postinst enables the service (it is installed disabled: docs/robot.md)"
fi

# --- files -------------------------------------------------------------------------------------------------------
expected=(
  ./etc/gripforce/gripforced.toml
  ./usr/bin/gripforce
  ./usr/sbin/gripforced
  ./usr/lib/systemd/system/gripforced.service
  ./usr/lib/systemd/system/gripforced@.service
  ./usr/lib/sysusers.d/gripforce.conf
  ./usr/share/gripforce/gripforce.dbc
  ./usr/share/man/man1/gripforce.1.gz
  ./usr/share/man/man8/gripforced.8.gz
  ./usr/share/doc/gripforce/README.md
  ./usr/share/doc/gripforce/robot.md
  ./usr/share/doc/gripforce/daemon.md
  ./usr/share/doc/gripforce/protocol.md
  ./usr/share/doc/gripforce/security.md
  ./usr/share/doc/gripforce/reliability.md
  ./usr/share/doc/gripforce/gp.md
  ./usr/share/doc/gripforce/model-format.md
  ./usr/share/doc/gripforce/real-data.md
)
dpkg-deb -c "$deb" >"$work/contents"
got=$(awk '$1 !~ /^d/ { print $6 }' "$work/contents" | sort)
want=$(printf '%s\n' "${expected[@]}" | sort)
if [ "$got" != "$want" ]; then
  bad "package contents differ from the expected files (< missing, > unexpected):"
  diff <(echo "$want") <(echo "$got") | grep '^[<>]' || true
fi
if awk '{ print $2 }' "$work/contents" | grep -vqx 'root/root'; then bad "files not owned by root/root"; fi
root=$work/root
dpkg -x "$deb" "$root"
for x in usr/bin/gripforce usr/sbin/gripforced; do
  [ "$(stat -c %a "$root/$x")" = 755 ] || bad "$x mode $(stat -c %a "$root/$x"), want 755"
  if file "$root/$x" | grep -q 'with debug_info'; then bad "$x not stripped"; fi
done
[ "$(stat -c %a "$root/etc/gripforce/gripforced.toml")" = 644 ] || bad "gripforced.toml mode is not 644"

# The binaries run from the scratch root.
"$root/usr/bin/gripforce" --help >"$work/help" || bad "gripforce --help failed"
grep -q 'Subcommands:' "$work/help" || bad "gripforce --help lists no sub-commands"
"$root/usr/bin/gripforce" train --help >/dev/null || bad "gripforce train --help failed"
"$root/usr/sbin/gripforced" --help >"$work/dhelp" || bad "gripforced --help failed"
grep -q 'Exit codes' "$work/dhelp" || bad "gripforced --help lacks the exit codes"
case $("$root/usr/sbin/gripforced" --version) in "gripforced $version (commit "*")") ;;
  *) bad "gripforced --version is not '$version (commit ...)': $("$root/usr/sbin/gripforced" --version)" ;;
esac
case $("$root/usr/bin/gripforce" --version) in "gripforce $version (commit "*")") ;;
  *) bad "gripforce --version is not '$version (commit ...)'" ;;
esac

# The man pages: gzip'd, a .TH header naming the program and version, rendered by man without a warning.
for page in gripforce:1 gripforced:8; do
  IFS=: read -r prog section <<<"$page"
  path=man$section/$prog.$section.gz
  f=$root/usr/share/man/$path
  gzip -t "$f" || { bad "$path is not gzip"; continue; }
  title=$(tr a-z A-Z <<<"$prog")
  zcat "$f" | grep -q "^\.TH $title \"$section\" .*\"$prog $version\"" ||
    bad "$path: no .TH $title \"$section\" ... \"$prog $version\" line"
  warnings=$(zcat "$f" | groff -man -Tutf8 -ww -z 2>&1 || true)
  [ -z "$warnings" ] || bad "$path: groff warns: $warnings"
  MANWIDTH=100 man -l "$f" >"$work/page" 2>/dev/null || bad "man -l $path failed"
  grep -q 'SYNOPSIS' "$work/page" || bad "$path renders without a SYNOPSIS"
done
MANWIDTH=100 man -l "$root/usr/share/man/man1/gripforce.1.gz" 2>/dev/null | grep -q 'gripforce train' ||
  bad "gripforce.1 lacks the sub-commands' help (COMMANDS: gripforce train)"

# The config parses (a model is needed for --check-config: the package ships none, and says so).
conf=$root/etc/gripforce/gripforced.toml
cmp -s "$conf" "$src/config/gripforced.toml" || bad "the packaged config differs from config/gripforced.toml"
if ! out=$("$root/usr/sbin/gripforced" --config "$conf" --model "$model" --check-config 2>&1); then
  bad "gripforced --check-config on the packaged config: $out"
fi
rc=0
out=$("$root/usr/sbin/gripforced" --config "$conf" --check-config 2>&1) || rc=$?
[ $rc -eq 3 ] && grep -q '/etc/gripforce/model.gpm' <<<"$out" ||
  bad "without a model, --check-config should exit 3 naming /etc/gripforce/model.gpm (got $rc: $out)"
cmp -s "$root/usr/share/gripforce/gripforce.dbc" "$src/config/gripforce.dbc" || bad "the packaged DBC differs"
# postinst, as dpkg --root runs it (DPKG_ROOT: the user into the scratch root, the host's systemd untouched).
if ! out=$(DPKG_ROOT=$root sh "$work/control/postinst" configure "" 2>&1); then bad "postinst configure: $out"; fi
grep -q '^gripforce:x:[0-9]*:[0-9]*:.*:/usr/sbin/nologin$' "$root/etc/passwd" 2>/dev/null ||
  bad "postinst created no system user gripforce in the scratch root"

# The installed units: the paths they name are the installed files; verify each (ExecStart pointed into the scratch
# root, man pages from it), the template as an instance.
units=$root/usr/lib/systemd/system
for u in gripforced.service gripforced@.service; do
  grep -q '^ExecStart=/usr/sbin/gripforced --config /etc/gripforce/' "$units/$u" ||
    bad "$u: ExecStart is not /usr/sbin/gripforced --config /etc/gripforce/..."
  for doc in $(grep '^Documentation=' "$units/$u" | grep -o 'file://[^ ]*' | sed 's|file://||'); do
    [ -f "$root$doc" ] || bad "$u: Documentation= $doc is not in the package"
  done
done
mkdir "$work/units"
sed "s|^ExecStart=/usr/sbin/gripforced|ExecStart=$root/usr/sbin/gripforced|" "$units/gripforced.service" \
  >"$work/units/gripforced.service"
sed "s|^ExecStart=/usr/sbin/gripforced|ExecStart=$root/usr/sbin/gripforced|" "$units/gripforced@.service" \
  >"$work/units/gripforced@can0.service"
for u in gripforced.service gripforced@can0.service; do
  if ! out=$(MANPATH=$root/usr/share/man systemd-analyze verify "$work/units/$u" 2>&1) || [ -n "$out" ]; then
    bad "systemd-analyze verify $u (installed):"; echo "$out"
  fi
done

[ $fail -eq 0 ] && echo "package: $(basename "$deb") ($(stat -c %s "$deb") bytes, ${#expected[@]} files) checked"
exit $fail
