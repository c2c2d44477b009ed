#!/usr/bin/env bash
# The Table I subset that scripts/test runs: one episode of every seen variation with the shipped
# BehAct model (models/behact_cpu.pt), through gateway -> brain -> actor -> bridge -> sim, seeds never
# used in training. Fails when seen_success falls below BEHACT_SUBSET_FLOOR.
#
# The floor is the seen bar for this subset, 0.80 (18 of 22); the shipped model's figures are in
# docs/results/README.md. Episodes are not bit-for-bit repeatable (DDS timing), so a borderline
# episode can move. Skips (exit 77) when the stack or the model is not there.
set -uo pipefail
root="${BEHACT_ROOT:-$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)}"
bin="${BEHACT_BIN:-$root/build/bin}"
floor="${BEHACT_SUBSET_FLOOR:-0.80}"
cd "$root"
for b in behact behact-sim behact-bridge behact-actor behact-brain behact-gateway; do
  [ -x "$bin/$b" ] || { echo "skip: $bin/$b not built"; exit 77; }
done
[ -f models/behact_cpu.pt ] || { echo "skip: no models/behact_cpu.pt"; exit 77; }
export OPENBLAS_NUM_THREADS=1
out="$("$bin/behact" eval --policy behact --variations seen --episodes 1 --threads 1 2>&1)"
rc=$?
echo "$out" | tail -n 40
[ $rc -eq 0 ] || { echo "behact eval exited $rc"; exit 1; }
line="$(echo "$out" | tail -n 1)"
seen="$(sed -n 's/^seen_success=\([0-9.]*\) .*/\1/p' <<<"$line")"
[ -n "$seen" ] || { echo "no contract line: $line"; exit 1; }
echo "seen subset success: $seen (floor $floor)"
awk -v s="$seen" -v f="$floor" 'BEGIN { exit !(s + 1e-9 >= f) }'
