#!/usr/bin/env bash
# Train an object SVM alone on tours of today's simulator, beside the shipped scene SVM and co-occurrence
# matrix: the recipe of candidate D in docs/mapping.md, "A detector trained on today's simulator" (measured on
# development tours; not shipped).
#
# Training seeds 100-199 only (1-10 are the held-out evaluation, 7 the demo; 200-299 development; 300+ the
# held-out map-building tours):
#   floor0  seeds 100-105  covering tours (--walk cover) of building.yaml's floor 0, 2000 s at 5 Hz
#   uc3m    seeds 100-109  covering tours, 600 s at 5 Hz
#   building seeds 100-159 random walks, 450 s at 1 Hz      } the tours of scripts/train_scene_svm.sh
#   uc3m    seeds 100-199  random walks, 200 s at 1 Hz      } (the same files when WORKDIR is shared)
# 137 000 frames, 46 000 labelled regions (every second frame). The covering tours look at every object, from
# close up and cut off by the image border too, as a teleoperator mapping a building does.
# About 20 min of simulation on 2 cores and 20 min of training on one (measured).
# Usage (from the repository root, in the project environment):
#   source scripts/semloc_env.sh && scripts/train_object_svm.sh [WORKDIR]
#   semloc map evaluate --seeds 200-204 --worlds floor0 --models out/object-svm   # compare on dev seeds
# OUT=DIR (default out/object-svm), JOBS=N (default 2).
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
semloc="${SEMLOC:-$root/.venv/bin/semloc}"
python="${PYTHON:-$root/.venv/bin/python}"
work="${1:-$root/.cache/scene-svm-1hz}"
jobs="${JOBS:-2}"
out="${OUT:-$root/out/object-svm}"
mkdir -p "$work" "$out"
recs=() todo=()
add() {  # kind world seed duration
  local f
  if [ "$1" = cover ]; then f="$work/$2-$3-cover.mcap"; else f="$work/$2-$3.mcap"; fi
  recs+=("$f")
  [ -s "$f" ] || todo+=("$1 $2 $3 $4 $f")
}
for seed in $(seq 100 105); do add cover floor0 "$seed" 2000; done
for seed in $(seq 100 109); do add cover uc3m "$seed" 600; done
for seed in $(seq 100 159); do add walk building "$seed" 450; done
for seed in $(seq 100 199); do add walk uc3m "$seed" 200; done
if [ "${#todo[@]}" -gt 0 ]; then
  echo "simulating ${#todo[@]} training tours into $work ($jobs at a time)" >&2
  # a tour is written under a temporary name and renamed when whole, so an interrupted run never reuses half a tour
  export SEMLOC_BIN="$semloc" PYTHON_BIN="$python" WORLDS_DIR="$root/worlds"
  printf '%s\n' "${todo[@]}" | xargs -P "$jobs" -L 1 sh -c '
    if [ "$0" = cover ]; then
      "$PYTHON_BIN" -c "import sys; from semloc.mapping.evaluate import truth_world, simulate_tour
simulate_tour(truth_world(sys.argv[1]), sys.argv[4], int(sys.argv[2]), float(sys.argv[3]), 5.0, \"cover\")" \
        "$1" "$2" "$3" "$4.part.mcap"
    else
      "$SEMLOC_BIN" simulate --world "$WORLDS_DIR/$1.yaml" --seed "$2" --duration "$3" --fps 1 \
        --out "$4.part.mcap" >/dev/null
    fi && mv "$4.part.mcap" "$4"'
fi
"$semloc" train --recordings "${recs[@]}" --object-svm-only --holdout-every 0 --out "$out" --seed 0 \
  --json "$work/object-svm-figures.json"
