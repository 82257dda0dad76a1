#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# `gripforce inspect` on a model whose provenance holds terminal escapes and bytes that are not UTF-8 (the
# trainer stores --instrument as given; a crafted file can hold anything): the text output carries no control
# byte (shown as \xNN), and --json is valid UTF-8 JSON (an invalid byte becomes U+FFFD, controls \u00NN).
#   tests/inspect_cli_test.sh GRIPFORCE_BINARY
set -uo pipefail
# shellcheck source=tests/support/cli_test.sh
. "$(dirname "$0")/support/cli_test.sh"
instrument=$'grip\e[2J\e]0;owned\a\xff\xc2\x9b\\é'
trainModel "$work/m.gpm" --max-points 50 --instrument "$instrument"

"$gripforce" inspect "$work/m.gpm" >"$work/text" || bad "inspect exited non-zero"
if LC_ALL=C grep -q $'[\x01-\x08\x0b-\x1f\x7f]' "$work/text"; then bad "inspect printed a control byte"; fi
LC_ALL=C grep -qF 'instrument:       grip\x1B[2J\x1B]0;owned\x07\xFF\xC2\x9B\\é' "$work/text" ||
  bad "instrument not shown escaped: $(grep instrument: "$work/text" | od -c | head -3)"

"$gripforce" inspect --json "$work/m.gpm" >"$work/json" || bad "inspect --json exited non-zero"
/usr/bin/python3 - "$work/json" <<'PY' || bad "inspect --json: not valid UTF-8 JSON with the instrument kept"
import json, sys
raw = open(sys.argv[1], "rb").read()
doc = json.loads(raw.decode("utf-8"))  # strict: an invalid byte raises
want = "grip\x1b[2J\x1b]0;owned\x07\ufffd\u009b\\\u00e9"
got = doc["provenance"]["instrument"]
if got != want:
    sys.exit(f"instrument {got!r}, want {want!r}")
if any(b < 0x20 and b not in (0x0a,) for b in raw):
    sys.exit("a raw control byte in the JSON")
PY
finish "inspect escapes provenance"
