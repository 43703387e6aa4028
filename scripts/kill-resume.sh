#!/usr/bin/env bash
# Kills `emo-train pipeline` with SIGKILL at N random moments (default 10: in the model stage,
# in the policy stage, during checkpoint writes, which this config makes frequent) and resumes
# each killed run with --resume. Every resumed run must end with the same bytes as a run never
# killed: the model, the warm-up model, the agent, the learning curve, the metrics log.
#   scripts/kill-resume.sh [N] [SEED]      (scripts/test.sh runs it with the defaults)
set -euo pipefail
cd "$(dirname "$0")/.."
n=${1:-10}
seed=${2:-1}
bin=${EMO_TRAIN:-${CARGO_TARGET_DIR:-target}/debug/emo-train}  # where cargo builds it, as scripts/quickstart.sh
[ -x "$bin" ] || cargo build -q -p emo-train
work=target/kill-resume
rm -rf "$work"
mkdir -p "$work"
export RAYON_NUM_THREADS=1
cat > "$work/c.toml" <<'TOML'
[warm_up]
max_epochs = 6
patience = 100
[regularise]
iterations = 120
rollout_starts = 200
refresh_every = 10
log_every = 10
[sac]
hidden = [32, 32]
batch_size = 64
[policy]
# Long enough that a run cannot finish inside a kill's wait: the markers go up to epoch 7, then
# up to 80 ms, and the fused updates of these 32-32 nets take well under a millisecond.
epochs = 12
steps_per_epoch = 300
rollout_every = 300
rollout_starts = 200
eval_episodes = 1
score_last = 2
checkpoint_every = 1
[diagnostics]
samples = 100
[informed]
# Algorithm 4 (the last run below): three rounds of 30 model steps and 2 policy epochs.
rounds = 3
model_steps = 30
policy_epochs = 2
TOML
data="$work/pendulum-random.hdf5"
"$bin" collect --quiet --env Pendulum-v1 --kind random --size 2000 --seed 3 --out "$data" >/dev/null
pipeline() { "$bin" pipeline --quiet --env Pendulum-v1 --dataset "$data" --config "$work/c.toml" --out "$1" "${@:2}"; }
outputs=(model.emo model.warm-up.emo agent.emo agent.curve.csv metrics.jsonl)
digest() { local dir=$1; shift; (cd "$dir" && sha256sum "${@:-${outputs[@]}}"); }  # DIR [FILE...]

pipeline "$work/reference" >/dev/null 2>&1
want=$(digest "$work/reference")

# Moments: a random checkpoint of the run (a warm-up epoch or a regularisation step of the model
# stage for odd runs, a policy epoch for even runs) is waited for, then a random 0-80 ms more;
# every third run is killed instead at the first checkpoint file write after that point.
RANDOM=$seed
same=0
for i in $(seq 1 "$n"); do
    out="$work/killed-$i"
    if [ $((i % 2)) -eq 1 ]; then
        file="$out/model.checkpoint.json"
        if [ $((RANDOM % 2)) -eq 0 ]; then
            marker="\"epochs\":$((1 + RANDOM % 5)),"
        else
            marker="\"step\":$((10 * (1 + RANDOM % 11))),"
        fi
    else
        file="$out/agent.checkpoint.json"
        marker="\"epoch\":$((1 + RANDOM % 7)),"
    fi
    jitter=$((RANDOM % 80))
    # The binary itself in the background (not a function: $! must be the process killed).
    "$bin" pipeline --quiet --env Pendulum-v1 --dataset "$data" --config "$work/c.toml" \
        --out "$out" >/dev/null 2>&1 &
    pid=$!
    until grep -qF "$marker" "$file" 2>/dev/null || ! kill -0 "$pid" 2>/dev/null; do sleep 0.002; done
    sleep "0.$(printf '%03d' "$jitter")"
    how="${jitter} ms after the checkpoint ${marker%,}"
    if [ $((i % 3)) -eq 0 ]; then
        until compgen -G "$out/.*checkpoint*.tmp-*" >/dev/null || ! kill -0 "$pid" 2>/dev/null; do :; done
        how="during the first checkpoint write after ${marker%,}"
    fi
    if ! kill -9 "$pid" 2>/dev/null; then
        wait "$pid" || true
        echo "run $i: finished before the kill (marker $marker never seen?)"
        exit 1
    fi
    wait "$pid" 2>/dev/null || true
    stage=model; [ -f "$out/model.emo" ] && stage=policy
    # The stage's checkpoint as the kill left it: where one is on disk, the resume must start
    # from it (a resume that quietly started the stage over would still end with the same bytes).
    checkpoint="$out/model.checkpoint.json"; [ "$stage" = policy ] && checkpoint="$out/agent.checkpoint.json"
    had_checkpoint=no; [ -f "$checkpoint" ] && had_checkpoint=yes
    pipeline "$out" --resume >/dev/null 2>"$out.resume.log" \
        || { echo "run $i: resume failed"; cat "$out.resume.log"; exit 1; }
    resumed=$(grep -o 'resumed [a-z -]*\(at\|after\) [a-z]* [0-9]*' "$out.resume.log" | head -1 || true)
    note="killed $how, in the $stage stage; ${resumed:-started the stage over}"
    if [ "$had_checkpoint" = yes ] && [ -z "$resumed" ]; then
        echo "run $i: $note, though $checkpoint was there"
        exit 1
    fi
    # The marker was seen in a checkpoint before the kill, so a resume of the marker's own phase
    # starts at that point or later, never earlier.
    case "$marker" in
        *'"epochs"'*) phase="the warm-up" ;;
        *'"step"'*) phase="the regularisation" ;;
        *) phase="policy learning" ;;
    esac
    seen=${marker//[^0-9]/}
    if [ -n "$resumed" ] && [[ "$resumed" == *"$phase"* ]] && [ "${resumed##* }" -lt "$seen" ]; then
        echo "run $i: $note, before the checkpoint $seen seen before the kill"
        exit 1
    fi
    if [ "$(digest "$out")" = "$want" ]; then
        same=$((same + 1))
        echo "run $i: $note: identical"
    else
        echo "run $i: $note: DIFFERENT"
        diff <(echo "$want") <(digest "$out") || true
    fi
done
echo "$same of $n killed and resumed runs end with the uninterrupted run's bytes"
[ "$same" -eq "$n" ]

# Algorithm 4 (`--method emo-informed`), killed in its second round (after the checkpoint of the
# first): its model and its rounds' streams are in the checkpoint too, so the same bytes.
informed=(model.informed.emo agent.emo agent.curve.csv metrics.jsonl)
pipeline "$work/informed-reference" --method emo-informed >/dev/null 2>&1
want=$(digest "$work/informed-reference" "${informed[@]}")
out="$work/informed-killed"
"$bin" pipeline --quiet --env Pendulum-v1 --dataset "$data" --config "$work/c.toml" \
    --method emo-informed --out "$out" >/dev/null 2>&1 &
pid=$!
until grep -qE '"informed":\{[^}]*"rounds":1[,}]' "$out/agent.checkpoint.json" 2>/dev/null || ! kill -0 "$pid" 2>/dev/null; do
    sleep 0.002
done
kill -9 "$pid" 2>/dev/null || { echo "emo-informed: finished before the kill"; exit 1; }
wait "$pid" 2>/dev/null || true
pipeline "$out" --method emo-informed --resume >/dev/null 2>"$out.resume.log" \
    || { echo "emo-informed: resume failed"; cat "$out.resume.log"; exit 1; }
grep -q 'resumed algorithm 4 after epoch [0-9]* (round 1)' "$out.resume.log" \
    || { echo "emo-informed: the resume did not start from round 1's checkpoint"; cat "$out.resume.log"; exit 1; }
if [ "$(digest "$out" "${informed[@]}")" = "$want" ]; then
    echo "emo-informed: killed in round 2, resumed from round 1's checkpoint: identical"
else
    echo "emo-informed: killed in round 2 and resumed: DIFFERENT"
    diff <(echo "$want") <(digest "$out" "${informed[@]}") || true
    exit 1
fi
