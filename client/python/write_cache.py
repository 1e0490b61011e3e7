#!/usr/bin/python3
"""Write a shardmesh cache (docs/cache-format.md) from numpy arrays, for any simulator.

    /usr/bin/python3 client/python/write_cache.py out.h5 [--frames 20] [--n 8]

The example: a jittered lattice block whose upper half separates from the lower half and
spins away. No tets and no bonds are stored, so `shardmesh replay` builds the rest mesh by
Delaunay and infers the breaks from stretch (the break_stretch attribute).
"""
import argparse

import h5py
import numpy as np


def write_cache(path, rest, frames, tets=None, bonds=None, broken=None, times=None, break_stretch=0.0):
    """rest: N x 3 float64; frames: F x N x 3 float32; broken: list of F int arrays (newly broken)."""
    rest = np.asarray(rest, dtype=np.float64)
    frames = np.asarray(frames, dtype=np.float32)
    f_count, n = frames.shape[0], rest.shape[0]
    assert frames.shape[1:] == (n, 3), "frames must be F x N x 3"
    broken = broken if broken is not None else [np.zeros(0, np.int32)] * f_count
    with h5py.File(path, "w") as h:
        h.attrs["format"] = "shardmesh-cache"
        h.attrs["version"] = np.int64(1)
        h.attrs["break_stretch"] = float(break_stretch)
        h.attrs["max_edge"] = 0.0
        h["rest/positions"] = rest
        if tets is not None:
            h["rest/tets"] = np.asarray(tets, dtype=np.int32)
        if bonds is not None:
            h["rest/bonds"] = np.asarray(bonds, dtype=np.int32)
        h.create_dataset("frames/positions", data=frames, chunks=(1, n, 3), shuffle=True,
                         compression="gzip", compression_opts=1, maxshape=(None, n, 3))
        h["frames/time"] = np.asarray(times if times is not None else np.full(f_count, np.nan), np.float64)
        offsets = np.zeros(f_count + 1, np.int64)
        offsets[1:] = np.cumsum([len(b) for b in broken])
        h["frames/broken_offsets"] = offsets
        if offsets[-1] > 0:
            h["frames/broken_ids"] = np.concatenate([np.asarray(b, np.int32) for b in broken])


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--frames", type=int, default=20)
    ap.add_argument("--n", type=int, default=8)
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    g = np.arange(a.n + 1, dtype=np.float64)
    rest = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    rest += rng.uniform(-0.15, 0.15, rest.shape)
    upper = rest[:, 2] > a.n / 2
    frames = []
    for k in range(a.frames):
        x = rest.copy()
        s = max(0, k - 2) * 0.15
        ang = s * 0.3
        c, si = np.cos(ang), np.sin(ang)
        centre = rest[upper].mean(0)
        d = rest[upper] - centre
        rot = np.stack([c * d[:, 0] - si * d[:, 1], si * d[:, 0] + c * d[:, 1], d[:, 2]], -1)
        x[upper] = centre + rot + np.array([0, 0, s])
        frames.append(x)
    write_cache(a.out, rest, np.array(frames), break_stretch=0.1)
    print(f"wrote {a.out}: {len(rest)} particles, {a.frames} frames")


if __name__ == "__main__":
    main()
