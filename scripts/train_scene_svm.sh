#!/usr/bin/env bash
# Train a scene SVM alone on simulated tours, beside the shipped object SVM and co-occurrence matrix: the
# recipe of docs/perception.md, "A scene SVM from more rooms" (candidates mA / mC there; not shipped).
#
# Training seeds 100-199 only (1-10 are the held-out evaluation, 7 the demo; 200-299 development):
#   uc3m      seeds 100-199  200 s each at 1 Hz, QVGA (laboratories, garages, classrooms)
#   building  seeds 100-159  450 s each at 1 Hz, QVGA (every scene type; many rooms per seed)
# 47 000 frames of 532 room instances (144 laboratories, 108 classrooms, 95 corridors, 91 offices, 79 garages,
# 15 kitchens). One frame a second spreads them over long tours: the geometric
# walk stops in front of a few objects a minute, so a short tour at 5 Hz holds few distinct looks of a room.
# Features: the bands layout with power normalisation (power 0.5), unmasked (MASK=1: objects masked out).
# About 10 min of simulation on 2 cores and 2 min of training (measured).
# Usage (from the repository root, in the project environment):
#   source scripts/semloc_env.sh && scripts/train_scene_svm.sh [WORKDIR]
#   python -m semloc.experiments.heldout --seeds 200 201 ... --models out/scene-svm   # compare on dev seeds
# OUT=DIR (default out/scene-svm), SCENE_C=C (default the scene SVM's 0.05), JOBS=N (default 2).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
semloc="${SEMLOC:-$root/.venv/bin/semloc}"
work="${1:-$root/.cache/scene-svm-1hz}"
jobs="${JOBS:-2}"
out="${OUT:-$root/out/scene-svm}"
mkdir -p "$work" "$out"
recs=() todo=()
add() {  # world seed duration
  local f="$work/$1-$2.mcap"; recs+=("$f")
  [ -s "$f" ] || todo+=("$1 $2 $3 $f")
}
for seed in $(seq 100 199); do add uc3m "$seed" 200; done
for seed in $(seq 100 159); do add building "$seed" 450; done
if [ "${#todo[@]}" -gt 0 ]; then
  echo "simulating ${#todo[@]} training tours into $work ($jobs at a time)" >&2
  # a tour is written under a temporary name and renamed when whole, so an interrupted run never reuses half a tour
  printf '%s\n' "${todo[@]}" | xargs -P "$jobs" -L 1 sh -c \
    '"$0" simulate --world "'"$root"'/worlds/$1.yaml" --seed "$2" --duration "$3" --fps 1 --out "$4.part.mcap" >/dev/null && mv "$4.part.mcap" "$4"' "$semloc"
fi
mask=(--no-mask-objects)
[ "${MASK:-0}" = 1 ] && mask=()
c=()
[ -n "${SCENE_C:-}" ] && c=(--scene-c "$SCENE_C")
"$semloc" train --recordings "${recs[@]}" --scene-svm-only "${mask[@]}" "${c[@]}" --out "$out" --seed 0 \
  --json "$work/figures.json"
