#!/usr/bin/env python3
"""Writes the committed seed corpora of the `npz_dataset` and `hdf5_dataset` fuzz targets.

Each seed is a cut-down (tens of rows) copy of a fixture in ../shared/data/ (written there by
Gymnasium, h5py and numpy), in the layouts the readers accept: D4RL HDF5 with gzip chunks,
infos/qpos and qvel, float64 with rewards N x 1, no next_observations/timeouts (behind a 512-byte
user block), the latest HDF5 format (checksummed metadata), Minari episodes; NPZ stored and
deflated, float32 and float64, without timeouts/next_observations. Small seeds keep libFuzzer fast.

    python3 fuzz/make_dataset_seeds.py [DATA_DIR]   # DATA_DIR defaults to ../shared/data

The files have no extension: the workspace ignores *.hdf5 and *.npz, and libFuzzer does not care.
"""
import os
import sys

import h5py
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = sys.argv[1] if len(sys.argv) > 1 else os.path.join(HERE, "..", "..", "shared", "data")
HDF5_OUT = os.path.join(HERE, "seeds", "hdf5_dataset")
NPZ_OUT = os.path.join(HERE, "seeds", "npz_dataset")


def d4rl_rows(name, n):
    with h5py.File(os.path.join(DATA, name)) as f:
        out = {}

        def take(key, obj):
            if isinstance(obj, h5py.Dataset):
                out[key] = obj[()] if obj.shape == () else obj[:n]

        f.visititems(take)
        return out


def write_d4rl(path, arrays, chunk_rows=None, compression=None, **file_kwargs):
    with h5py.File(path, "w", **file_kwargs) as f:
        for key, value in arrays.items():
            if isinstance(value, (bytes, str)) or np.ndim(value) == 0:
                f[key] = value
                continue
            chunks = None
            if chunk_rows:
                chunks = (min(chunk_rows, len(value)),) + value.shape[1:]
            f.create_dataset(key, data=value, chunks=chunks, compression=compression)


def main():
    os.makedirs(HDF5_OUT, exist_ok=True)
    os.makedirs(NPZ_OUT, exist_ok=True)

    hopper = d4rl_rows("hopper-random-5k.hdf5", 40)
    # Make sure the seed holds a termination and a timeout (episode ends of both kinds).
    assert hopper["terminals"].any(), "no terminal in the first rows"
    hopper["timeouts"][len(hopper["timeouts"]) // 2] = True
    write_d4rl(os.path.join(HDF5_OUT, "d4rl-hopper-gzip-chunks"), hopper, chunk_rows=16,
               compression="gzip")
    small = {k: v for k, v in d4rl_rows("hopper-random-5k.hdf5", 12).items()
             if not k.startswith("infos")}
    write_d4rl(os.path.join(HDF5_OUT, "d4rl-hopper-latest-format"), small, libver="latest")

    f64 = d4rl_rows("halfcheetah-random-4k-f64.hdf5", 24)
    f64 = {k: v for k, v in f64.items() if not k.startswith("infos")}
    assert f64["rewards"].shape == (24, 1) and f64["observations"].dtype == np.float64
    write_d4rl(os.path.join(HDF5_OUT, "d4rl-f64-rewards-nx1-contiguous"), f64)

    no_next = d4rl_rows("halfcheetah-random-4k-no-next.hdf5", 24)
    no_next = {k: v for k, v in no_next.items() if not k.startswith("infos")}
    assert "next_observations" not in no_next and "timeouts" not in no_next
    no_next["terminals"][10] = True
    write_d4rl(os.path.join(HDF5_OUT, "d4rl-no-next-no-timeouts-userblock"), no_next,
               chunk_rows=8, userblock_size=512)

    with h5py.File(os.path.join(DATA, "walker2d-random-3k-minari.hdf5")) as src, \
            h5py.File(os.path.join(HDF5_OUT, "minari-walker2d-3-episodes"), "w") as dst:
        steps = [5, 4, 3]
        for k, (key, t) in enumerate(zip(["episode_0", "episode_1", "episode_2"], steps)):
            e, g = src[key], dst.create_group(key)
            g.attrs["id"] = np.int64(k)
            g.attrs["total_steps"] = np.int64(t)
            g["observations"] = e["observations"][: t + 1]
            for name in ["actions", "rewards", "terminations", "truncations"]:
                g[name] = e[name][:t]
            g["terminations"][t - 1] = k == 0
            g["truncations"][t - 1] = k != 0
        dst.attrs["total_episodes"] = np.int64(len(steps))
        dst.attrs["total_steps"] = np.int64(sum(steps))

    z = np.load(os.path.join(DATA, "halfcheetah-random-4k.npz"))
    rows = {k: z[k][:24] for k in z.files}
    rows["timeouts"][12] = True

    def savez(name, fn, arrays):
        path = os.path.join(NPZ_OUT, name)
        with open(path, "wb") as f:  # a file object: numpy adds no .npz suffix
            fn(f, **arrays)

    savez("halfcheetah-stored", np.savez, rows)
    savez("halfcheetah-deflated", np.savez_compressed, rows)
    f64_rows = {k: (v.astype(np.float64) if v.dtype == np.float32 else v) for k, v in rows.items()}
    f64_rows["rewards"] = f64_rows["rewards"].reshape(-1, 1)
    savez("halfcheetah-f64-rewards-nx1", np.savez, f64_rows)
    savez("halfcheetah-no-next-no-timeouts", np.savez,
          {k: v[:16] for k, v in rows.items() if k not in ("next_observations", "timeouts")})

    for d in (HDF5_OUT, NPZ_OUT):
        for name in sorted(os.listdir(d)):
            print(f"{os.path.relpath(os.path.join(d, name), HERE)}: "
                  f"{os.path.getsize(os.path.join(d, name))} bytes")


if __name__ == "__main__":
    main()
