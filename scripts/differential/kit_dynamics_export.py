"""Writes an OfflineRL-Kit dynamics checkpoint as plain little-endian f32 arrays plus a JSON index.

Run with the anchor's Python (torch installed), e.g.
    runs/anchor/venv/bin/python scripts/differential/kit_dynamics_export.py \
        --model-dir RUN/model --out runs/diff/kit-dynamics
The Kit saves `dynamics.pth` (EnsembleDynamicsModel's state dict) and the input scaler
(`mu.npy`, `std.npy`) in its run's `model/` folder. The output is `OUT/index.json` (shapes,
elites, byte offsets) and `OUT/weights.f32`, which `cargo run --release --example
import_kit_ensemble` turns into member .emo files. Nothing here trains or changes the weights.
"""
import argparse
import json
import os

import numpy as np
import torch


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model-dir", required=True, help="the Kit run's model/ folder")
    p.add_argument("--out", required=True, help="output folder")
    a = p.parse_args()
    state = torch.load(os.path.join(a.model_dir, "dynamics.pth"), map_location="cpu")
    mu = np.load(os.path.join(a.model_dir, "mu.npy")).astype(np.float32).reshape(-1)
    std = np.load(os.path.join(a.model_dir, "std.npy")).astype(np.float32).reshape(-1)
    layers = sorted(k[: -len(".weight")] for k in state if k.startswith("backbones.") and k.endswith(".weight"))
    layers.sort(key=lambda k: int(k.split(".")[1]))
    out_w = state["output_layer.weight"].numpy()  # [M, hidden, 2 * (d + 1)]
    out_b = state["output_layer.bias"].numpy()  # [M, 1, 2 * (d + 1)]
    members = out_w.shape[0]
    n_out = out_w.shape[2] // 2
    os.makedirs(a.out, exist_ok=True)
    blob = bytearray()
    index = {"members": members, "elites": [int(i) for i in state["elites"].tolist()],
             "input_mean": None, "input_std": None, "log_var_max": None, "log_var_min": None,
             "member": []}

    def put(arr):
        arr = np.ascontiguousarray(arr, dtype="<f4")
        start = len(blob)
        blob.extend(arr.tobytes())
        return {"offset": start, "shape": list(arr.shape)}

    index["input_mean"] = put(mu)
    index["input_std"] = put(std)
    index["log_var_max"] = put(state["max_logvar"].numpy().reshape(-1))
    index["log_var_min"] = put(state["min_logvar"].numpy().reshape(-1))
    for k in range(members):
        trunk = []
        for name in layers:
            w = state[name + ".weight"].numpy()[k]  # [in, out]: the Kit's einsum 'bij,bjk->bik'
            b = state[name + ".bias"].numpy()[k].reshape(-1)
            trunk.append({"w": put(w), "b": put(b)})
        index["member"].append({
            "trunk": trunk,
            "mean_head": {"w": put(out_w[k][:, :n_out]), "b": put(out_b[k].reshape(-1)[:n_out])},
            "log_var_head": {"w": put(out_w[k][:, n_out:]), "b": put(out_b[k].reshape(-1)[n_out:])},
        })
    with open(os.path.join(a.out, "weights.f32"), "wb") as f:
        f.write(bytes(blob))
    with open(os.path.join(a.out, "index.json"), "w") as f:
        json.dump(index, f, indent=1)
    print(f"{members} members ({len(layers)} hidden layers, {n_out} outputs), elites {index['elites']} -> {a.out}")


if __name__ == "__main__":
    main()
