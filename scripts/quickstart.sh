#!/usr/bin/env bash
# The README's main job, end to end on a fresh machine: fetch MuJoCo (the same setup step the
# tests and CI use), train an EMO dynamics model on the halfcheetah fixture with the quickstart
# preset, and measure in the real simulator whether its uncertainty tracks its true error.
# Becomes the full pipeline (SAC policy, evaluation, agent.emo) with the pipeline issue.
set -euo pipefail
cd "$(dirname "$0")/.."
data=../shared/data/halfcheetah-random-4k-f64.hdf5
out=runs/quickstart/model.emo

./scripts/setup-mujoco.sh
cargo build --release -p emo-train --features mujoco
bin=target/release/emo-train
"$bin" dataset-info "$data"
"$bin" model --dataset "$data" --preset quickstart --out "$out"
"$bin" calibrate --model "$out" --env HalfCheetah-v4 --dataset "$data" --samples 500
"$bin" inspect "$out"
echo "done: the model is $out; its report, metrics and calibration plot are beside it"
