#!/usr/bin/env bash
# Reproduce the accuracy figures quoted in the README (what `make evaluate` runs): for the 10 held-out
# seeds (1-10, never trained or tuned on) of each bundled world (worlds/uc3m.yaml, worlds/building.yaml),
# a 240 s recording at 10 fps replayed once through the full pipeline with the shipped models:
#   step-level scene accuracy of P0 and P(xi|O) (min, mean), object precision/recall per class,
#   node/room gains and MAP accuracies with and without semantics (docs/model.md §10).
# Output: out/evaluate/summary.md and summary.json (recordings deleted unless KEEP=1).
# About 6 min on 2 cores (the geometric walk gives 30-55 observation steps in 240 s). Fewer seeds: SEEDS="1 2 3"; other models: MODELS=DIR.
set -euo pipefail
cd "$(dirname "$0")/.."
# duration and frame rate: the module's defaults (DURATION_S, FPS in semloc/experiments/heldout.py), unless set
args=(--jobs "${JOBS:-2}" --out "${OUT:-out/evaluate}" --seeds ${SEEDS:-1 2 3 4 5 6 7 8 9 10})
[ -n "${DURATION:-}" ] && args+=(--duration "$DURATION")
[ -n "${FPS:-}" ] && args+=(--fps "$FPS")
[ -n "${MODELS:-}" ] && args+=(--models "$MODELS")
[ "${KEEP:-0}" = 1 ] && args+=(--keep)
python -m semloc.experiments.heldout "${args[@]}"
