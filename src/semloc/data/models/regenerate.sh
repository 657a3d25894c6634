#!/usr/bin/env bash
# Regenerate the shipped default models (src/semloc/data/models/*.slm) reproducibly.
#
# Training worlds and seeds (never the evaluation ones: uc3m seeds 1-20 are
# reserved for evaluation and the demo uses seed 7):
#   uc3m      seeds 100-129   40 s each at 5 Hz, QVGA (30 laboratories, garages and classrooms)
#   building  seeds 100-111   90 s each at 5 Hz, QVGA (every scene type; many rooms per seed)
# Each seed draws its own rooms (the renderer's per-type appearance
# distributions), so the scene model sees 40+ rooms of every type.
# About 4 min of simulation and 7.5 min of training (held-out fit, then the final fit) on 2 cores.
# Usage (from the repository root, in the project environment):
#   source scripts/semloc_env.sh && src/semloc/data/models/regenerate.sh [WORKDIR]
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
work="${1:-$root/.cache/default-models-v2}"
semloc="${SEMLOC:-$root/.venv/bin/semloc}"
mkdir -p "$work"
recs=()
sim() {  # world seed duration
  local f="$work/$1-$2.mcap"; recs+=("$f")
  [ -s "$f" ] || "$semloc" simulate --world "$root/worlds/$1.yaml" --seed "$2" --duration "$3" --fps 5 --out "$f" >/dev/null
}
for seed in $(seq 100 129); do sim uc3m "$seed" 40; done
for seed in $(seq 100 111); do sim building "$seed" 90; done
"$semloc" train --recordings "${recs[@]}" --out "$here" --seed 0 --json "$work/figures.json"
