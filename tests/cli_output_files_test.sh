#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Every file the CLI writes appears whole or not at all (issue 15 item 5, drivers/output_file.hpp): on a full
# disk (the shell's file-size limit, SIGXFSZ ignored, so writes fail with EFBIG) `sim`, `retime`, `train`,
# `eval --write-csv` and `eval --write-forces` fail with exit 2 and a message naming the file, and the old
# file is left byte for byte, with no temporary beside it; a symbolic link or device at the output path is
# refused and left as it was; `predict`, `inspect` and `eval` fail when standard output cannot be written.
# `retime` refuses times beyond the offline clock. `-` as an output is standard output (retime, eval), with
# every message on standard error, or refused where the output is two files or binary (sim, import, train);
# no command writes over one of its inputs (the same file by device and inode: a second name, a hard link);
# `train` finds an output it cannot create before the fit. (`import` is tested in tests/mrdlab_import_test.cpp.)
#   tests/cli_output_files_test.sh GRIPFORCE_BINARY
set -uo pipefail
# shellcheck source=tests/support/cli_test.sh
. "$(dirname "$0")/support/cli_test.sh"
trainModel "$work/m.gpm" --max-points 100

# full_disk KIB FILE... -- CMD...: CMD with a file-size limit of KIB KiB must exit 2, name the first FILE with
# "write failed" or "fsync", and leave every FILE as it was (each holds "old <name>" first) with no temporary.
full_disk() {
  local kib=$1
  shift
  local files=()
  while [ "$1" != "--" ]; do files+=("$1"); shift; done
  shift
  local f
  for f in "${files[@]}"; do echo "old $(basename "$f")" >"$f"; done
  local err rc
  err=$(bash -c 'trap "" XFSZ; ulimit -f "$0"; exec "$@"' "$kib" "$@" 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "$*: exit $rc under a $kib KiB limit, want 2 ($err)"
  case $err in *"${files[0]}: write failed"* | *"${files[0]}: fsync failed"*) ;;
    *) bad "$*: message does not name ${files[0]}: $err" ;;
  esac
  for f in "${files[@]}"; do
    [ "$(cat "$f")" = "old $(basename "$f")" ] || bad "$*: $f was changed"
  done
  if ls -A "$work" | grep -q '\.tmp-'; then bad "$*: temporary left: $(ls -A "$work" | grep '\.tmp-')"; fi
}

full_disk 64 "$work/s.log" "$work/s.log.truth.csv" -- "$gripforce" sim --duration-s 2 -o "$work/s.log"
full_disk 64 "$work/r.log" -- "$gripforce" retime "$work/in.log" -o "$work/r.log"
full_disk 1 "$work/t.gpm" -- "$gripforce" train "$work/in.log" --estimator gp2 --hyper paper \
  --max-points 100 -q -o "$work/t.gpm"
full_disk 64 "$work/e.csv" -- "$gripforce" eval "$work/in.log" -m "$work/m.gpm" --write-csv "$work/e.csv"
full_disk 64 "$work/f.log" -- "$gripforce" eval "$work/in.log" -m "$work/m.gpm" --write-forces "$work/f.log"

# The same commands without the limit succeed and replace the old files (the failures above were the limit's).
"$gripforce" retime "$work/in.log" -o "$work/r.log" >/dev/null || bad "retime without a limit"
[ "$(head -c 1 "$work/r.log")" = "(" ] || bad "retime did not replace r.log"
"$gripforce" eval "$work/in.log" -m "$work/m.gpm" --write-csv "$work/e.csv" --write-forces "$work/f.log" \
  >/dev/null || bad "eval without a limit"
head -1 "$work/e.csv" | grep -q '^time_us,' || bad "eval did not replace e.csv"

# Far times are an error, never a signed overflow (UBSan): a start beyond the clock, a log pushed past it.
"$gripforce" retime "$work/in.log" -o "$work/r2.log" --start-s 1e300 >/dev/null 2>&1
[ $? -eq 2 ] || bad "retime --start-s 1e300: want exit 2"
err=$("$gripforce" retime "$work/in.log" -o "$work/r2.log" --start-s 9223368436 --period-us 1000000 2>&1)
rc=$?
[ "$rc" -eq 2 ] || bad "retime past the clock: exit $rc, want 2"
case $err in *"beyond the offline tools' clock"*) ;; *) bad "retime past the clock: message: $err" ;; esac
[ ! -e "$work/r2.log" ] || bad "retime past the clock left r2.log"

# A symbolic link at the output path: refused, the link and its target unchanged.
echo precious >"$work/victim"
for cmd in "sim --duration-s 0.1 -o" "retime $work/in.log -o" "identify $work/in.log -o" "offset $work/in.log -o" \
  "train $work/in.log --estimator gp2 --hyper paper --max-points 50 -q -o" \
  "eval $work/in.log -m $work/m.gpm --write-csv" "eval $work/in.log -m $work/m.gpm --write-forces"; do
  ln -sfn "$work/victim" "$work/link"
  # shellcheck disable=SC2086 # the command's words
  err=$("$gripforce" $cmd "$work/link" 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "$cmd LINK: exit $rc, want 2"
  case $err in *"$work/link: is a symbolic link"*) ;; *) bad "$cmd LINK: message: $err" ;; esac
  [ -L "$work/link" ] && [ "$(cat "$work/victim")" = precious ] || bad "$cmd LINK: link or target changed"
done

# A device at the output path (as root, train once replaced /dev/full with a regular file).
err=$("$gripforce" train "$work/in.log" --estimator gp2 --hyper paper --max-points 50 -q -o /dev/full 2>&1)
rc=$?
[ "$rc" -eq 2 ] || bad "train -o /dev/full: exit $rc, want 2"
case $err in *"/dev/full: is not a regular file"*) ;; *) bad "train -o /dev/full: message: $err" ;; esac
[ -c /dev/full ] || bad "/dev/full is no longer a character device"

# Standard output that cannot be written.
stdout_full() {
  local err rc
  err=$("$@" 2>&1 >/dev/full)
  rc=$?
  [ "$rc" -ne 0 ] || bad "$* >/dev/full exited 0"
  case $err in *"cannot write to standard output"* | *"No space left on device"*) ;;
    *) bad "$* >/dev/full: message: $err" ;;
  esac
}
stdout_full "$gripforce" inspect "$work/m.gpm"
stdout_full "$gripforce" inspect --json "$work/m.gpm"
stdout_full "$gripforce" eval "$work/in.log" -m "$work/m.gpm"
stdout_full "$gripforce" version
stdout_full "$gripforce" predict "$work/m.gpm" --header </dev/null

# "-" is standard output: the data alone there, the messages on standard error, no file named "-".
cd "$work" || exit 1
"$gripforce" retime in.log --motor-only -o - >"$work/r-stdout.log" 2>"$work/r-stderr" || bad "retime -o -: failed"
"$gripforce" retime in.log --motor-only -o "$work/r-file.log" >/dev/null || bad "retime -o FILE: failed"
cmp -s "$work/r-stdout.log" "$work/r-file.log" || bad "retime -o - differs from retime -o FILE"
grep -q '^retime: in.log -> -: ' "$work/r-stderr" || bad "retime -o -: summary not on stderr: $(cat "$work/r-stderr")"
"$gripforce" eval in.log -m m.gpm --write-csv - >"$work/e-stdout.csv" 2>"$work/e-stderr" || bad "eval --write-csv -"
"$gripforce" eval in.log -m m.gpm --write-csv "$work/e-file.csv" >/dev/null || bad "eval --write-csv FILE"
cmp -s "$work/e-stdout.csv" "$work/e-file.csv" || bad "eval --write-csv - differs from the file"
grep -q '^jaw ' "$work/e-stderr" || bad "eval --write-csv -: report not on stderr"
"$gripforce" eval in.log -m m.gpm --write-forces - >"$work/f-stdout.log" 2>/dev/null || bad "eval --write-forces -"
"$gripforce" eval in.log -m m.gpm --write-forces "$work/f-file.log" >/dev/null || bad "eval --write-forces FILE"
cmp -s "$work/f-stdout.log" "$work/f-file.log" || bad "eval --write-forces - differs from the file"
for cmd in "eval in.log -m m.gpm --write-csv - --write-forces" "sim --duration-s 0.1 -o" \
  "train in.log --hyper paper --max-points 50 -q -o" "import mrdlab $work/none.TXT -o"; do
  # shellcheck disable=SC2086 # the command's words
  err=$("$gripforce" $cmd - 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "$cmd -: exit $rc, want 2"
  case $err in *"-o -:"* | *"standard output"*) ;; *) bad "$cmd -: message: $err" ;; esac
done
ls -A "$work" | grep -qx -- '-.*\|-' && bad "a file named '-' was created: $(ls -A "$work")"
cd - >/dev/null || exit 1

# No command overwrites one of its inputs, whatever the name (the same name, a hard link, another path).
cp "$work/in.log" "$work/x.log"
cp "$work/in.log.truth.csv" "$work/x.log.truth.csv"
ln -f "$work/x.log" "$work/x-hard.log"
cp "$work/m.gpm" "$work/mx.gpm"
cp "$work/x.log" "$work/x.orig"
for cmd in "retime $work/x.log -o $work/x.log" "retime $work/x.log -o $work/x-hard.log" \
  "retime $work/x.log -o $work/../$(basename "$work")/x.log" \
  "train $work/x.log --hyper paper --max-points 50 -q -o $work/x-hard.log" \
  "eval $work/x.log -m $work/mx.gpm --write-csv $work/x.log" \
  "eval $work/x.log -m $work/mx.gpm --write-forces $work/mx.gpm" \
  "eval $work/x.log -m $work/mx.gpm --write-csv $work/x.log.truth.csv" \
  "import mrdlab $work/x.log -o $work/x-hard.log"; do
  # shellcheck disable=SC2086 # the command's words
  err=$("$gripforce" $cmd 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "$cmd: exit $rc, want 2"
  case $err in *"is also the input"*) ;; *) bad "$cmd: message: $err" ;; esac
done
cmp -s "$work/x.log" "$work/x.orig" || bad "an input log was changed"
cmp -s "$work/mx.gpm" "$work/m.gpm" || bad "the model input was changed"

# train finds an output it cannot create before the fit, exit 2 (the fit would take minutes on real data).
err=$("$gripforce" train "$work/in.log" --hyper cv --max-points 500 -o "$work/no/such/dir/m.gpm" 2>&1 >/dev/null)
rc=$?
[ "$rc" -eq 2 ] || bad "train -o into a missing directory: exit $rc, want 2"
case $err in *"$work/no/such/dir/m.gpm: cannot create"*) ;; *) bad "train -o missing dir: message: $err" ;; esac
case $err in *"sweep"* | *"jaw"*) bad "train -o missing dir: it trained first: $err" ;; esac

finish "cli output files"
