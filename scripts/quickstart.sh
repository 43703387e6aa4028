#!/usr/bin/env bash
# The README's main job, end to end on a fresh machine (about 12 minutes here, more than half
# of it the first build): fetch MuJoCo (the same setup step the tests and CI use), collect a small random
# halfcheetah dataset in MuJoCo, run the pipeline with the quickstart preset (EMO model: NLL
# warm-up then entropy regularisation; SAC in the pessimistic MDP; evaluation in MuJoCo;
# agent.emo with model and policy), check the model's uncertainty against its true error in the
# simulator, and show the file.
set -euo pipefail
cd "$(dirname "$0")/.."
out=runs/quickstart
data=$out/halfcheetah-random-50k.hdf5

./scripts/setup-mujoco.sh
cargo build --release -p emo-train
bin="${CARGO_TARGET_DIR:-target}/release/emo-train"
mkdir -p "$out"
[ -f "$data" ] || "$bin" collect --env HalfCheetah-v4 --kind random --size 50000 --out "$data"
"$bin" dataset-info "$data"
"$bin" pipeline --dataset "$data" --env HalfCheetah-v4 --preset quickstart --out "$out"
"$bin" calibrate --model "$out/model.emo" --env HalfCheetah-v4 --dataset "$data" --samples 500
"$bin" inspect "$out/agent.emo"
echo "done: the agent (EMO model + SAC policy) is $out/agent.emo; the report is $out/report.md"
