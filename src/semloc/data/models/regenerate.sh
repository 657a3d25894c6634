#!/usr/bin/env bash
# Regenerate the shipped default models (src/semloc/data/models/*.slm) reproducibly.
#
# Training worlds and seeds (never the evaluation ones: uc3m seeds 1-20 are
# reserved for evaluation and the demo uses seed 7):
#   uc3m      seeds 100, 101, 102   180 s each at 10 Hz, QVGA
#   building  seeds 100, 101        300 s each at 10 Hz, QVGA
# Usage (from the repository root, in the project environment):
#   source scripts/semloc_env.sh && src/semloc/data/models/regenerate.sh [WORKDIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
work="${1:-$root/.cache/default-models}"
semloc="${SEMLOC:-$root/.venv/bin/semloc}"
mkdir -p "$work"
recs=()
for seed in 100 101 102; do
  f="$work/uc3m-$seed.mcap"; recs+=("$f")
  [ -s "$f" ] || "$semloc" simulate --world "$root/worlds/uc3m.yaml" --seed "$seed" --duration 180 --fps 10 --out "$f"
done
for seed in 100 101; do
  f="$work/building-$seed.mcap"; recs+=("$f")
  [ -s "$f" ] || "$semloc" simulate --world "$root/worlds/building.yaml" --seed "$seed" --duration 300 --fps 10 --out "$f"
done
"$semloc" train --recordings "${recs[@]}" --out "$here" --seed 0 --json "$work/figures.json"
