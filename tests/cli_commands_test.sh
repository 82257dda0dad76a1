#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The command line itself (tools/gripforce.cpp, cmd_version, cmd_train, cmd_retime): an unknown command is
# named with the list of commands, --version works for both binaries, `version` prints the commit, compiler and
# every library it promises, a model records version and commit, `train -c` reads a site's protocol map (and
# without it a remapped log gets a hint naming the IDs), `retime` defaults to the 1 kHz control period.
#   tests/cli_commands_test.sh GRIPFORCE_BINARY GRIPFORCED_BINARY
set -uo pipefail
gripforced=$2
# shellcheck source=tests/support/cli_test.sh
. "$(dirname "$0")/support/cli_test.sh"

# Unknown commands, at the top and one level down.
err=$("$gripforce" frobnicate 2>&1 >/dev/null)
rc=$?
[ "$rc" -eq 2 ] || bad "frobnicate: exit $rc, want 2"
case $err in *"unknown command 'frobnicate'; commands: version, sim, import, train, predict, inspect, eval, retime, identify, offset"*) ;;
  *) bad "frobnicate: message: $err" ;;
esac
err=$("$gripforce" import frob x 2>&1 >/dev/null)
[ $? -eq 2 ] || bad "import frob: want exit 2"
case $err in *"gripforce import: unknown command 'frob'; commands: mrdlab"*) ;; *) bad "import frob: $err" ;; esac
for args in "" "import" "-x" "import -x"; do
  # shellcheck disable=SC2086 # the words
  err=$("$gripforce" $args 2>&1 >/dev/null)
  rc=$?
  [ "$rc" -eq 2 ] || bad "'gripforce $args': exit $rc, want 2"
  case $err in *"no command given; commands: "* | *"option '-x' before a command; commands: "*) ;;
    *) bad "'gripforce $args': message: $err" ;;
  esac
done
"$gripforce" --help >/dev/null || bad "--help: nonzero exit"
"$gripforce" import --help >/dev/null || bad "import --help: nonzero exit"
# The help is read whole first: grep -q stops reading at its match, and under pipefail the writer's SIGPIPE
# would fail the check.
train_help=$("$gripforce" train --help)
printf '%s\n' "$train_help" | grep -q -- '-c,--config' || bad "train --help does not list -c"

# --version and version.
for bin in "$gripforce" "$gripforced"; do
  out=$("$bin" --version 2>&1)
  rc=$?
  [ "$rc" -eq 0 ] || bad "$bin --version: exit $rc: $out"
  printf '%s\n' "$out" | grep -Eq '^gripforced? [0-9]+\.[0-9]+\.[0-9]+ \(commit [^)]+\)$' ||
    bad "$bin --version: $out"
done
commit=$("$gripforce" --version | sed -E 's/.*\(commit (.*)\)$/\1/')
[ -n "$commit" ] || bad "no commit in --version"
out=$("$gripforce" version)
[ $? -eq 0 ] || bad "version: nonzero exit"
for lib in Eigen fmt spdlog 'toml++' CLI11 NLopt libsocketcan libsystemd; do
  printf '%s\n' "$out" | grep -Eq "^$(printf '%s' "$lib" | sed 's/+/\\+/g') [0-9]+(\.[0-9]+)*$" ||
    bad "version: no version line for $lib: $out"
done
printf '%s\n' "$out" | grep -Eq '^compiler: [A-Za-z]+ [0-9]' || bad "version: no compiler line: $out"
[ "$(printf '%s\n' "$out" | head -1)" = "$("$gripforce" --version)" ] || bad "version's first line is not --version"

# train --estimator: gp2, gp3 or auto; anything else is refused before training (exit 2). auto prints each
# candidate's blocked-CV RMSE per jaw and its choice, and writes the chosen kind (tests/train_model_test.cpp
# checks the rule and the numbers).
err=$("$gripforce" train "$work/in.log" --estimator foo -q -o "$work/foo.gpm" 2>&1 >/dev/null)
[ $? -eq 2 ] || bad "train --estimator foo: want exit 2"
case $err in *"--estimator"*"foo"*) ;; *) bad "train --estimator foo: message: $err" ;; esac
[ ! -e "$work/foo.gpm" ] || bad "train --estimator foo wrote a model"
printf '%s\n' "$train_help" | grep -q 'auto: trains both' || bad "train --help does not describe --estimator auto"
out=$("$gripforce" train "$work/in.log" --estimator auto --hyper paper --max-points 20 -q -o "$work/auto.gpm")
[ $? -eq 0 ] || bad "train --estimator auto failed: $out"
[ "$(printf '%s\n' "$out" | grep -c '^train: auto: gp[23] \(left \|right\) jaw  blocked-CV RMSE [0-9.]* N')" -eq 4 ] ||
  bad "train --estimator auto: not one score line per candidate and jaw: $out"
chosen=$(printf '%s\n' "$out" | sed -n 's/^train: auto: chose \(gp[23]\): .*/\1/p')
[ -n "$chosen" ] || bad "train --estimator auto: no choice line: $out"
kind=$("$gripforce" inspect "$work/auto.gpm" | sed -n 's/^kind: *//p')
[ "$kind" = "$chosen" ] || bad "train --estimator auto chose '$chosen' but wrote '$kind'"

# train --rest-input[=torque[:L]|play[:S]]: bad values and GP3 + wrist + rest (5 inputs) refused with exit 2 and
# no model; a valid one is stored and shown by inspect (docs/gp.md, "The jaw at rest").
for arg in --rest-input=foo --rest-input=torque:0 --rest-input=play:x --rest-input=torque:101; do
  err=$("$gripforce" train "$work/in.log" "$arg" -q -o "$work/rest.gpm" 2>&1 >/dev/null)
  [ $? -eq 2 ] || bad "train $arg: want exit 2"
  case $err in *"--rest-input takes torque or play"*) ;; *) bad "train $arg: message: $err" ;; esac
done
err=$("$gripforce" train "$work/in.log" --estimator gp3 --wrist-input --rest-input -q -o "$work/rest.gpm" 2>&1 >/dev/null)
[ $? -eq 2 ] || bad "train gp3 --wrist-input --rest-input: want exit 2"
case $err in *"needs 5 inputs"*) ;; *) bad "train gp3 --wrist-input --rest-input: message: $err" ;; esac
[ ! -e "$work/rest.gpm" ] || bad "a refused --rest-input wrote a model"
trainModel "$work/rest.gpm" --rest-input=play:0.002 --max-points 50
rest_text=$("$gripforce" inspect "$work/rest.gpm")
rest_json=$("$gripforce" inspect --json "$work/rest.gpm")
printf '%s\n' "$rest_text" | grep -q '^inputs: *3 (.*, tau_nm, rest_play_rad)$' ||
  bad "inspect: the play rest input is not the last input"
printf '%s\n' "$rest_text" | grep -q '^rest input: *play: .* S = 0.002 rad$' || bad "inspect: no rest input line with S"
printf '%s\n' "$rest_json" | grep -q '"rest_input":"play","rest_travel_rad":0.002' || bad "inspect --json: no rest input"
printf '%s\n' "$train_help" | grep -q -- '--rest-input \[KIND\[:RAD\]\]' || bad "train --help does not list --rest-input"

# A model records the version and the commit of the build that trained it.
trainModel "$work/m.gpm" --coupling none --max-points 50
tool=$("$gripforce" inspect "$work/m.gpm" | sed -n 's/^tool version: *//p')
[ "$tool" = "$("$gripforce" --version | sed 's/^gripforce //; s/(commit /(/')" ] ||
  bad "model tool version '$tool' is not the build's version and commit"

# train -c: a log recorded with a site's own map. Without the map: the hint; with it: a model whose motors
# and inputs are those of the default log's.
sed -E 's/ 11([0-3])#/ 51\1#/; s/ 300#/ 700#/' "$work/in.log" >"$work/remap.log"
printf '[protocol]\nmotor_base_id = 0x510\nsensor_id = 0x700\n' >"$work/site.toml"
err=$("$gripforce" train "$work/remap.log" --hyper paper --coupling none -q -o "$work/r.gpm" 2>&1 >/dev/null)
rc=$?
[ "$rc" -eq 2 ] || bad "remapped log without -c: exit $rc, want 2"
case $err in *"0 complete cycles"*"10000 frames read, 10000 of them with IDs outside the protocol map (0x510, 0x511, 0x512, 0x513, 0x700)"*"expects motor frames 0x110..0x113 and force-sensor frames 0x300"*"-c CONFIG"*) ;;
  *) bad "remapped log without -c: message: $err" ;;
esac
[ ! -e "$work/r.gpm" ] || bad "a failed train left r.gpm"
if ls -A "$work" | grep -q '\.tmp-'; then bad "a failed train left its temporary: $(ls -A "$work")"; fi
"$gripforce" train "$work/remap.log" --hyper paper --coupling none --max-points 50 -q -c "$work/site.toml" \
  -o "$work/r.gpm" >/dev/null || bad "train -c site.toml failed"
# The same samples as the default-protocol log: the same training points and hyperparameters.
modelFields() { "$gripforce" inspect --json "$1" | tr ',' '\n' | grep -Ev '"(model|bytes|source_name|source_sha256|created_unix_s)"'; }
modelFields "$work/m.gpm" >"$work/m.json"
modelFields "$work/r.gpm" >"$work/r.json"
[ "$(wc -l <"$work/m.json")" -gt 10 ] || bad "inspect --json gave too little: $(cat "$work/m.json")"
cmp -s "$work/m.json" "$work/r.json" || bad "train -c: the model differs from the default log's (beyond provenance)"
"$gripforce" eval "$work/remap.log" -m "$work/r.gpm" -c "$work/site.toml" >/dev/null || bad "eval -c of the model"
printf 'protocol = 3\n' >"$work/bad.toml"
err=$("$gripforce" train "$work/remap.log" -q -c "$work/bad.toml" -o "$work/r2.gpm" 2>&1 >/dev/null)
[ $? -eq 2 ] || bad "train -c bad.toml: want exit 2"
case $err in *"bad.toml"*) ;; *) bad "train -c bad.toml: message does not name the file: $err" ;; esac

# retime's default period is the control period: consecutive motor-frame cycles 1 ms apart.
"$gripforce" retime "$work/in.log" --motor-only -o "$work/r.log" >/dev/null || bad "retime failed"
t0=$(sed -n 1p "$work/r.log" | sed -E 's/^\(([0-9]+)\.([0-9]+)\).*/\1\2/')
t1=$(sed -n 5p "$work/r.log" | sed -E 's/^\(([0-9]+)\.([0-9]+)\).*/\1\2/')
[ $((10#$t1 - 10#$t0)) -eq 1000 ] || bad "retime default period: $((10#$t1 - 10#$t0)) us, want 1000"

finish "cli commands"
