#!/usr/bin/env bash
# Reproduce the accuracy figures quoted in the README (what `make evaluate` runs):
#   1. perception on held-out uc3m recordings (seeds 1-3, never used in training):
#      object precision/recall per class, scene accuracy of P0 and P(ξ|O);
#   2. the full pipeline on the same seeds: docs/model.md §10 figures;
#   3. the full pipeline over 6 seeds (mean ± std), through `semloc demo --pipeline-seeds`.
# Output: out/evaluate/*.txt (and the recordings, deleted at the end unless KEEP=1).
set -euo pipefail
cd "$(dirname "$0")/.."
out="${OUT:-out/evaluate}"
mkdir -p "$out"
seeds="${SEEDS:-1 2 3}"
for s in $seeds; do
  semloc simulate --world worlds/uc3m.yaml --seed "$s" --duration 120 --fps 10 --out "$out/uc3m-$s-10hz.mcap" >/dev/null
  semloc train --evaluate "$out/uc3m-$s-10hz.mcap" --map worlds/uc3m.yaml | tee "$out/perception-seed$s.txt"
  semloc simulate --world worlds/uc3m.yaml --seed "$s" --duration 120 --out "$out/uc3m-$s.mcap" >/dev/null
  semloc replay "$out/uc3m-$s.mcap" --map worlds/uc3m.yaml --out "$out/run-seed$s.jsonl" | tee "$out/pipeline-seed$s.txt"
done
semloc demo --out "$out/seeds" --experiments none --duration 30 --pipeline-seeds "${PIPELINE_SEEDS:-6}" \
  --pipeline-duration "${PIPELINE_DURATION:-90}" | tee "$out/pipeline-seeds.txt"
[ "${KEEP:-0}" = 1 ] || rm -f "$out"/*.mcap
echo "figures in $out/"
