#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# The structure the build promises (docs/architecture.md): every source file is compiled into exactly one
# target and linked from there, never compiled again into another (compile_commands.json lists each
# compilation).
#   tests/build_structure_test.sh BINARY_DIR
set -uo pipefail
bin=$1
db=$bin/compile_commands.json
[ -f "$db" ] || { echo "FAIL: $db missing (CMAKE_EXPORT_COMPILE_COMMANDS)"; exit 1; }
/usr/bin/python3 - "$db" <<'PY'
import collections, json, sys
entries = json.load(open(sys.argv[1]))
count = collections.Counter(e["file"] for e in entries)
twice = sorted(f for f, n in count.items() if n > 1)
for f in twice:
    print(f"FAIL: compiled {count[f]} times: {f}")
if not entries:
    print("FAIL: no compilations listed")
    sys.exit(1)
print(f"{len(count)} source files, each compiled once" if not twice else f"{len(twice)} files compiled more than once")
sys.exit(1 if twice else 0)
PY
