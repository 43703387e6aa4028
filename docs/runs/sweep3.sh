#!/usr/bin/env bash
# MOPO with lambda 2.5 (the EMO runs' value) on both datasets, after sweep2.sh, reusing each
# dataset's ensemble (members do not depend on lambda; the pipeline keeps finished members).
set -u
cd "$(dirname "$0")/../.."
while pgrep -f docs/runs/sweep2.sh >/dev/null; do sleep 20; done
BIN=target/release/emo-train
for data in medium-100k random-100k; do
  src=runs/real/halfcheetah-$data-mopo
  while [ ! -f "$src/report.json" ]; do sleep 30; done
  out=runs/real/halfcheetah-$data-mopo-lambda-2.5
  if [ -f "$out/report.json" ]; then continue; fi
  mkdir -p "$out" && cp -rn "$src/ensemble" "$out/"
  echo "== $(date -u +%H:%M:%S) $data mopo lambda 2.5"
  /usr/bin/time -f "wall %e s" $BIN pipeline --dataset runs/data/halfcheetah-$data.hdf5 --env HalfCheetah-v4 \
    --out "$out" --method mopo --config docs/runs/real-mopo-2.5.toml --quiet --resume 2>&1 | grep -v "^epoch" | tail -3
done
echo "== $(date -u +%H:%M:%S) sweep3 done"
