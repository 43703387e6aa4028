#!/usr/bin/env bash
# lambda beyond MOPO's published value, for EMO on the medium data (docs/results.md).
set -u
cd "$(dirname "$0")/../.."
BIN=target/release/emo-train
for l in 2.5 5; do
  for method in emo nll-penalty; do
    out=runs/real/halfcheetah-medium-100k-$method-lambda-$l
    if [ -f "$out/report.json" ]; then continue; fi
    # The model does not depend on lambda: reuse the emo run's (the pipeline keeps a finished
    # model stage on --resume), so only the policy stage runs.
    mkdir -p "$out" && cp -n runs/real/halfcheetah-medium-100k-emo/model.* "$out/"
    echo "== $(date -u +%H:%M:%S) medium $method lambda $l"
    /usr/bin/time -f "wall %e s" $BIN pipeline --dataset runs/data/halfcheetah-medium-100k.hdf5 --env HalfCheetah-v4 \
      --out "$out" --method $method --config docs/runs/real-lambda-$l.toml --quiet --resume 2>&1 | grep -v "^epoch" | tail -3
  done
done
echo "== $(date -u +%H:%M:%S) sweep done"
