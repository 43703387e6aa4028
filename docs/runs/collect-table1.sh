#!/usr/bin/env bash
# The datasets of issue 10's protocol: random, medium and medium-replay of halfcheetah, hopper
# and walker2d (100,000 rows each: 1M does not fit this machine's sessions), from two
# independent behaviour-SAC runs (random: uniform actions, the seed its episodes' resets and
# actions): collection seed 1 (tuning) and seed 2 (reporting). Run from the workspace root;
# each SAC file takes 10 to 30 minutes (random: seconds); a killed collect resumes with the
# same command.
#   docs/runs/collect-table1.sh [SEED...]      (default: 1 2)
set -euo pipefail
bin=${EMO_TRAIN:-${CARGO_TARGET_DIR:-target}/release/emo-train}
mkdir -p runs/data
# (Not "${@:-1 2}": quoted, that default is one word, "1 2".)
seeds=("$@")
[ ${#seeds[@]} -gt 0 ] || seeds=(1 2)
for seed in "${seeds[@]}"; do
  for env in HalfCheetah-v4 Hopper-v4 Walker2d-v4; do
    task=$(echo "${env%-v4}" | tr '[:upper:]' '[:lower:]')
    for kind in random medium medium-replay; do
      out="runs/data/$task-$kind-s$seed-100k.hdf5"
      [ -f "$out" ] && { echo "kept $out"; continue; }
      "$bin" collect --env "$env" --kind "$kind" --size 100000 --seed "$seed" \
        --config docs/runs/collect-sac.toml --out "$out" --resume
      "$bin" dataset-info "$out" | tail -n 2
    done
  done
done
