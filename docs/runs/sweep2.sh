#!/usr/bin/env bash
# Algorithm 4 (emo-informed) on the medium data, after sweep.sh (docs/results.md).
set -u
cd "$(dirname "$0")/../.."
while pgrep -f docs/runs/sweep.sh >/dev/null; do sleep 20; done
BIN=target/release/emo-train
for l in 2.5; do
  out=runs/real/halfcheetah-medium-100k-emo-informed-lambda-$l
  if [ -f "$out/report.json" ]; then continue; fi
  cfg=docs/runs/real-lambda-$l.toml
  mkdir -p "$out" && cp -n runs/real/halfcheetah-medium-100k-emo/model.* "$out/"
  echo "== $(date -u +%H:%M:%S) medium emo-informed lambda $l"
  /usr/bin/time -f "wall %e s" $BIN pipeline --dataset runs/data/halfcheetah-medium-100k.hdf5 --env HalfCheetah-v4 \
    --out "$out" --method emo-informed --config $cfg --quiet --resume 2>&1 | grep -v "^epoch" | tail -3
done
echo "== $(date -u +%H:%M:%S) sweep2 done"
