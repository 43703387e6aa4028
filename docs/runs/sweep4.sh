#!/usr/bin/env bash
# lambda 0.5 on the random data, for emo and nll-penalty (docs/results.md), reusing the models.
set -u
cd "$(dirname "$0")/../.."
BIN=target/release/emo-train
for method in emo nll-penalty; do
  out=runs/real/halfcheetah-random-100k-$method-lambda-0.5
  if [ -f "$out/report.json" ]; then continue; fi
  mkdir -p "$out" && cp -n runs/real/halfcheetah-random-100k-emo/model.* "$out/"
  echo "== $(date -u +%H:%M:%S) random $method lambda 0.5"
  /usr/bin/time -f "wall %e s" $BIN pipeline --dataset runs/data/halfcheetah-random-100k.hdf5 --env HalfCheetah-v4 \
    --out "$out" --method $method --config docs/runs/real-lambda-0.5.toml --quiet --resume 2>&1 | grep -v "^epoch" | tail -3
done
echo "== $(date -u +%H:%M:%S) sweep4 done"
