"""How much a dynamics ensemble's holdout MSE depends on which rows are held out.

Run with the anchor's Python (torch installed), e.g.
    runs/anchor/venv/bin/python scripts/differential/holdout_spread.py \
        --model-dir RUN/model --dataset runs/data/halfcheetah-medium-s1-100k.hdf5
It loads an OfflineRL-Kit dynamics checkpoint (`dynamics.pth`, `mu.npy`, `std.npy`), predicts
every row's `[delta s, r]`, and prints each member's MSE over all rows and the mean of the 5 best
members' MSE over many random holdout draws of the Kit's size (mean, standard deviation,
percentiles): the noise in comparing two runs whose holdouts were drawn apart.
"""
import argparse
import os

import h5py
import numpy as np
import torch


def predict_means(state, x):
    """The members' mean predictions for inputs `x` (already scaled), `[M, N, d + 1]`."""
    h = torch.tensor(x, dtype=torch.float32)[None].repeat(state["output_layer.weight"].shape[0], 1, 1)
    k = 0
    while f"backbones.{k}.weight" in state:
        h = torch.einsum("bij,bjk->bik", h, state[f"backbones.{k}.weight"]) + state[f"backbones.{k}.bias"]
        h = h * torch.sigmoid(h)
        k += 1
    out = torch.einsum("bij,bjk->bik", h, state["output_layer.weight"]) + state["output_layer.bias"]
    return out[..., : out.shape[-1] // 2].detach().numpy()


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model-dir", required=True, help="the Kit run's model/ folder")
    p.add_argument("--dataset", required=True, help="the D4RL-layout HDF5 file it was trained on")
    p.add_argument("--holdout", type=int, default=1000, help="rows per draw (the Kit's cap)")
    p.add_argument("--draws", type=int, default=2000)
    p.add_argument("--elites", type=int, default=5)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    with h5py.File(a.dataset, "r") as f:
        o, act, o2, r = (f[k][:] for k in ("observations", "actions", "next_observations", "rewards"))
    state = torch.load(os.path.join(a.model_dir, "dynamics.pth"), map_location="cpu")
    mu = np.load(os.path.join(a.model_dir, "mu.npy")).reshape(-1)
    sd = np.load(os.path.join(a.model_dir, "std.npy")).reshape(-1)
    x = (np.concatenate([o, act], 1) - mu) / sd
    y = np.concatenate([o2 - o, r.reshape(-1, 1)], 1)
    err = ((predict_means(state, x) - y[None]) ** 2).mean(2)  # [M, N]
    print("each member's MSE over all rows (its training rows included):", np.round(err.mean(1), 3))
    rng = np.random.default_rng(a.seed)
    draws = np.array([
        np.sort(err[:, rng.choice(len(y), a.holdout, replace=False)].mean(1))[: a.elites].mean()
        for _ in range(a.draws)
    ])
    print(f"mean of the {a.elites} best over {a.draws} draws of {a.holdout} rows: "
          f"{draws.mean():.3f} (sd {draws.std():.3f}, 5th to 95th percentile "
          f"{np.percentile(draws, 5):.3f} to {np.percentile(draws, 95):.3f})")


if __name__ == "__main__":
    main()
