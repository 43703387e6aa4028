#!/usr/bin/env bash
# The real runs: 4 methods x 2 collected halfcheetah datasets, one after another, resumable.
set -u
cd "$(dirname "$0")/../.."
BIN=target/release/emo-train
for data in medium-100k random-100k; do
  for method in emo nll nll-penalty mopo; do
    out=runs/real/halfcheetah-$data-$method
    if [ -f "$out/report.json" ]; then continue; fi
    echo "== $(date -u +%H:%M:%S) $data $method"
    /usr/bin/time -f "wall %e s" $BIN pipeline --dataset runs/data/halfcheetah-$data.hdf5 --env HalfCheetah-v4 \
      --out "$out" --method $method --config docs/runs/real.toml --quiet --resume 2>&1 | grep -v "^epoch" | tail -4
  done
done
echo "== $(date -u +%H:%M:%S) all done"
