#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# A binary carries no offline GP training code: it does not load NLopt (ldd), has no nlopt symbol, defined or
# undefined (nm), and defines none of the functions the training library defines (every global function in
# nm of the gripforce_training archive, plus gripforce::cli::trainGpModel of the CLI).
#   tests/no_training_code_test.sh BINARY TRAINING_ARCHIVE [--expect-training]
# --expect-training inverts the verdict. The self-test runs it on the CLI, which must contain training code, to
# show that the check can fail. A binary without symbols (stripped) or an archive whose symbols cannot be read
# is an error, never a pass.
set -euo pipefail
bin=$1
archive=$2
mode=${3:-}
[ -x "$bin" ] || { echo "ERROR: $bin is not an executable"; exit 2; }
[ -f "$archive" ] || { echo "ERROR: $archive not found"; exit 2; }

# Global function names (T) in gripforce:: that a file defines, demangled, one per line.
functions() { nm -C --defined-only "$1" | sed -n 's/^[0-9a-f]* T \(gripforce::.*\)$/\1/p' | sort -u; }

training=$(functions "$archive")
for required in 'gripforce::est::trainJaw(' 'gripforce::est::logMarginalLikelihood(' \
  'gripforce::est::optimiseHyper(' 'gripforce::est::selectSubset(' 'gripforce::est::fitCoupling('; do
  if ! grep -qF "$required" <<<"$training"; then
    echo "ERROR: $archive defines no $required...: cannot tell training code apart"; exit 2
  fi
done
defined=$(functions "$bin")
if ! grep -qF 'gripforce::est::GpJawPredictor::load(' <<<"$defined"; then
  echo "ERROR: $bin has no readable gripforce symbols (stripped?): cannot check it"; exit 2
fi

found=()
libs=$(ldd "$bin")
if grep -qi nlopt <<<"$libs"; then found+=("ldd: $(grep -i nlopt <<<"$libs" | awk '{print $1}' | tr '\n' ' ')"); fi
nlopt_symbols=$({ nm -C "$bin"; nm -C -D "$bin" 2>/dev/null || true; } | grep -ci nlopt || true)
if [ "$nlopt_symbols" -gt 0 ]; then found+=("$nlopt_symbols nlopt symbols"); fi
shared=$(comm -12 <(echo "$training") <(echo "$defined"))
shared_count=$(grep -c . <<<"$shared" || true)
if [ "$shared_count" -gt 0 ]; then found+=("$shared_count training functions, e.g. $(head -n 1 <<<"$shared")"); fi
if grep -qF 'gripforce::cli::trainGpModel(' <<<"$defined"; then found+=("gripforce::cli::trainGpModel"); fi

echo "$(basename "$bin"): checked against $(grep -c . <<<"$training") functions of $(basename "$archive") and nlopt"
if [ ${#found[@]} -eq 0 ]; then
  if [ "$mode" = --expect-training ]; then echo "FAIL: no training code found, but it was expected"; exit 1; fi
  echo "no training code"
  exit 0
fi
printf 'training code: %s\n' "${found[@]}"
if [ "$mode" = --expect-training ]; then echo "found, as expected: the check detects training code"; exit 0; fi
echo "FAIL: $(basename "$bin") must not link the offline training (docs/gp.md)"
exit 1
