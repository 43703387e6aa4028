#!/usr/bin/env bash
# The trainer against PyTorch at the project's shapes, side by side on this machine: the
# anchor (../shared/anchors/torch_anchor.py) and a PyTorch regularisation step with 1 and 2
# threads, then emo's criterion benches, back to back in one run, and one table of ratios (emo /
# PyTorch's best of 1 and 2 threads; emo's best of its one- and two-thread benches).
#   scripts/bench-vs-torch.sh            (sets up the anchor's venv in runs/anchor/venv if missing)
# Absolute times on a shared machine move from run to run; the ratios are what to quote.
set -euo pipefail
cd "$(dirname "$0")/.."
venv=${ANCHOR_VENV:-runs/anchor/venv}
anchor=../shared/anchors/torch_anchor.py
if [ ! -x "$venv/bin/python" ] || ! "$venv/bin/python" -c "import torch" 2>/dev/null; then
  echo "== the anchor's venv ($venv): python3 -m venv, pip install torch==2.15.0 numpy (PyPI)"
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q torch==2.15.0 numpy
fi
out=target/bench-vs-torch
mkdir -p "$out"
echo "== PyTorch, 1 and 2 threads"
"$venv/bin/python" "$anchor" 1 | tee "$out/torch-1.json"
"$venv/bin/python" "$anchor" 2 | tee "$out/torch-2.json"
# The anchor has no regularisation step (equation 4: the NLL on 256 rows of D plus alpha times
# the entropy term on 256 rollout rows, one Adam step): this is its train step's network and
# optimiser with that loss, so the regularisation row compares like with like.
for t in 1 2; do
  "$venv/bin/python" - "$t" <<'PY' | tee "$out/torch-reg-$t.json"
import json, sys, time
import torch, torch.nn as nn
torch.set_num_threads(int(sys.argv[1])); torch.manual_seed(0)
OBS, ACT, H = 17, 6, 200
trunk = nn.Sequential(nn.Linear(OBS + ACT, H), nn.SiLU(), nn.Linear(H, H), nn.SiLU(),
                      nn.Linear(H, H), nn.SiLU(), nn.Linear(H, H), nn.SiLU())
mu_head, lv_head = nn.Linear(H, OBS + 1), nn.Linear(H, OBS + 1)
params = [*trunk.parameters(), *mu_head.parameters(), *lv_head.parameters()]
opt = torch.optim.Adam(params, lr=1e-3)
xb, yb, xr = torch.randn(256, OBS + ACT), torch.randn(256, OBS + 1), torch.randn(256, OBS + ACT)
def step():
    h = trunk(xb); mu, lv = mu_head(h), lv_head(h)
    l1 = (0.5 * (lv + (mu - yb) ** 2 * torch.exp(-lv))).sum(-1).mean()
    l2 = (-0.5 * lv_head(trunk(xr))).sum(-1).mean()
    opt.zero_grad(); (l1 + 0.1 * l2).backward(); opt.step()
for _ in range(20): step()
t = time.perf_counter()
for _ in range(300): step()
print(json.dumps({"regularise_step_ms": (time.perf_counter() - t) / 300 * 1e3}))
PY
done
echo "== emo (criterion, one thread unless a bench says 2 threads)"
# bench PACKAGE BENCH [FILTER (a regex)]: one "test NAME ... bench: N ns/iter" line per bench.
bench() { cargo bench -q -p "$1" --bench "$2" -- --output-format bencher ${3:+"$3"} 2>/dev/null | grep '^test ' || true; }
{
  bench emo-core inference 'predict/halfcheetah'
  bench emo-train training 'warm_up_step|regularise_step|ensemble_step'
  bench emo-train policy
} | tee "$out/emo.txt"
python3 - "$out" "$(lscpu | sed -n 's/^Model name: *//p' | head -1)" <<'PY'
import json, re, sys
out, cpu = sys.argv[1], sys.argv[2]
t1, t2 = (json.load(open(f"{out}/torch-{n}.json")) for n in (1, 2))
for t, n in ((t1, 1), (t2, 2)):
    t.update(json.load(open(f"{out}/torch-reg-{n}.json")))
emo = {}
for line in open(f"{out}/emo.txt"):
    m = re.match(r"test (.+?) \.\.\. bench:\s+([\d,]+) ns/iter", line)
    if m:
        emo[m.group(1).strip()] = int(m.group(2).replace(",", "")) / 1e6  # ms
def pick(pattern):
    hits = [v for k, v in emo.items() if re.search(pattern, k)]
    return min(hits) if hits else None
rows = [
    ("model train step, batch 256 (NLL + Adam)", "train_step_ms", pick(r"^warm_up_step")),
    ("regularisation step, batch 256 + 256", "regularise_step_ms", pick(r"^regularise_step")),
    ("7-member ensemble train step", "ensemble7_train_step_ms", pick(r"^ensemble_step")),
    ("SAC update, 256-256, batch 256", "sac_update_ms", pick(r"^sac/update")),
    ("model step, batch 50,000 (with rules)", "predict_batch50k_ms", pick(r"model step only")),
    ("rollout step, batch 50,000 (policy + model + rules)", "predict_batch50k_ms", pick(r"policy actions \+ model step(, F32, 2 threads)?$")),
    ("rollout step, batch 50,000, bf16 (rollout_precision)", "predict_batch50k_ms", pick(r"policy actions \+ model step, Bf16")),
    ("model predict, batch 1 (emo-core, best kernel)", "predict_batch1_us", pick(r"^predict/halfcheetah")),
    # The same steps by chains of candle ops (the path before the fused one), for the record.
    ("model train step, candle path", "train_step_ms", pick(r"^candle/warm_up_step")),
    ("regularisation step, candle path", "regularise_step_ms", pick(r"^candle/regularise_step")),
    ("7-member ensemble train step, candle path", "ensemble7_train_step_ms", pick(r"^candle/ensemble_step")),
    ("SAC update, candle path", "sac_update_ms", pick(r"^sac/candle update")),
]
print(f"\nmachine: {cpu}; PyTorch {t1.get('torch')}\n")
print("| work | PyTorch 1 thread | PyTorch 2 threads | emo | emo / PyTorch's best |")
print("|---|---|---|---|---|")
for name, key, ours in rows:
    unit = "us" if key.endswith("_us") else "ms"
    a, b = t1.get(key), t2.get(key)
    if ours is not None and unit == "us":
        ours *= 1000.0
    best = min(x for x in (a, b) if x is not None) if (a or b) else None
    ratio = f"{ours / best:.2f}" if ours is not None and best else "-"
    f = lambda x: "-" if x is None else f"{x:.2f} {unit}"
    print(f"| {name} | {f(a)} | {f(b)} | {f(ours)} | {ratio} |")
PY
