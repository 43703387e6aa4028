#!/usr/bin/env bash
# `emo-train sweep --slurm --submit` through a real Slurm (scripts/slurm-local.sh up brings up a
# single-node one), against the same sweep run here with --jobs 2: a two-run grid of a tiny
# Pendulum config, submitted as a job array, waited for, tabled; the two tables must agree
# (seeded runs are deterministic), and a second submission must find nothing left to run.
set -euo pipefail
cd "$(dirname "$0")/../.."

cargo build -q -p emo-train
exe="$(realpath "${CARGO_TARGET_DIR:-target}")/debug/emo-train"  # where cargo builds it
work="$PWD/target/slurm-test"
rm -rf "$work" && mkdir -p "$work"
cd "$work"

"$exe" collect --quiet --env Pendulum-v1 --kind random --size 3000 --seed 4 --out pendulum-random.hdf5 >/dev/null
cat > tiny.toml <<'TOML'
[sac]
hidden = [64, 64]
batch_size = 128
actor_lr = 1e-3
critic_lr = 1e-3
alpha_lr = 1e-3
[warm_up]
max_epochs = 5
[regularise]
iterations = 60
rollout_starts = 200
refresh_every = 30
log_every = 30
[policy]
epochs = 3
steps_per_epoch = 100
rollout_every = 100
rollout_starts = 300
eval_episodes = 2
score_last = 2
checkpoint_every = 1
[diagnostics]
samples = 200
TOML
cat > grid.toml <<'TOML'
methods = ["emo"]
seeds = [1, 2]
config = "tiny.toml"
[[datasets]]
path = "pendulum-random.hdf5"
env = "Pendulum-v1"
TOML

"$exe" sweep --grid grid.toml --out slurm-sweep --slurm --submit --slurm-time 00:10:00 --slurm-mem 1G | tee submit.txt
grep -q "submitted job array" submit.txt
job=$(sed -n 's/.*submitted job array \([0-9]*\).*/\1/p' submit.txt)

# Wait for the array to leave the queue (5 minutes at most).
for _ in $(seq 1 300); do
  if [ -z "$(squeue -h -j "$job" 2>/dev/null)" ]; then break; fi
  sleep 1
done
if [ -n "$(squeue -h -j "$job" 2>/dev/null)" ]; then
  echo "slurm test: job $job still queued after 5 minutes" >&2; squeue >&2; scancel "$job" || true; exit 1
fi
for seed in 1 2; do
  log="slurm-sweep/slurm/logs/pendulum-random_emo_seed-$seed.log"
  test -s "$log" || { echo "slurm test: no log $log" >&2; ls slurm-sweep/slurm/logs >&2; exit 1; }
done
"$exe" table slurm-sweep >/dev/null

"$exe" sweep --grid grid.toml --out local-sweep --jobs 2 --quiet
"$exe" table local-sweep >/dev/null

# Everything but the wall clock (the last column) must agree.
strip() { cut -d, -f1-11 "$1"; }
if ! diff <(strip slurm-sweep/table.csv) <(strip local-sweep/table.csv); then
  echo "slurm test: the Slurm sweep's table differs from the local one" >&2; exit 1
fi
test "$(wc -l < slurm-sweep/table.csv)" -eq 2 || { echo "slurm test: expected one table line" >&2; exit 1; }
grep -q '^pendulum-random,emo,return,2,2,' slurm-sweep/table.csv \
  || { echo "slurm test: both seeds should be in the table" >&2; cat slurm-sweep/table.csv >&2; exit 1; }

# Finished cells are not submitted again.
"$exe" sweep --out slurm-sweep --slurm --submit | tee again.txt
grep -q "nothing to submit" again.txt
echo "slurm test: job array $job ran both cells; its table equals the local --jobs 2 table"
