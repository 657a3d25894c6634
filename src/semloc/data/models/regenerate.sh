#!/usr/bin/env bash
# Regenerate the shipped default models (src/semloc/data/models/*.slm) reproducibly.
#
# Training worlds and seeds: training seeds 100-199 only (1-10 are the held-out
# evaluation, 7 the demo; 200-299 development/tuning; 300-319 map building):
#   uc3m      seeds 100-159   40 s each at 5 Hz, QVGA (60 laboratories, garages and classrooms)
#   building  seeds 100-129   90 s each at 5 Hz, QVGA (every scene type; many rooms per seed)
# Each seed draws its own rooms (the renderer's per-type appearance
# distributions), so the scene model sees 100+ room instances of the common types:
# a scene model trained on few rooms keys on those rooms' colours (issue #13).
# About 10 min of simulation and 20 min of training (held-out fit, then the final fit) on 2 cores.
# Usage (from the repository root, in the project environment):
#   source scripts/semloc_env.sh && src/semloc/data/models/regenerate.sh [WORKDIR]
# OUT=DIR writes the models there instead of over the shipped ones (to compare first).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
root="$(cd "$here/../../../.." && pwd)"
semloc="${SEMLOC:-$root/.venv/bin/semloc}"
# FPS=1 UC3M_S=200 BUILDING_S=450 BLOCK=18: the same frame count spread over 5x the time (docs/perception.md,
# "Retrained at 1 Hz"). The defaults are the recipe of the shipped models, which were trained on the simulator
# before its geometric walk (the same recipe on today's simulator gives other models).
fps="${FPS:-5}" uc3m_s="${UC3M_S:-40}" building_s="${BUILDING_S:-90}" block="${BLOCK:-90}"
# recordings are reused when present, so the default WORKDIR is one per recipe (never a mix of two)
work="${1:-$root/.cache/default-models-v2-${fps}hz-${uc3m_s}s-${building_s}s}"
mkdir -p "$work"
recs=()
sim() {  # world seed duration
  local f="$work/$1-$2.mcap"; recs+=("$f")
  [ -s "$f" ] || "$semloc" simulate --world "$root/worlds/$1.yaml" --seed "$2" --duration "$3" --fps "$fps" --out "$f" >/dev/null
}
for seed in $(seq 100 159); do sim uc3m "$seed" "$uc3m_s"; done
for seed in $(seq 100 129); do sim building "$seed" "$building_s"; done
out="${OUT:-$here}"
mkdir -p "$out"
"$semloc" train --recordings "${recs[@]}" --out "$out" --seed 0 --block "$block" --json "$work/figures.json"
