#!/usr/bin/python3
"""A small numpy simulation meshed live by shardmesh: a brittle bar dropped onto a ridge.

A jittered lattice bar of particles joined by springs (to neighbours within 1.8 spacings)
falls under gravity onto a narrow ridge under its middle; the free ends keep falling, the bar
bends over the ridge, the springs across a weakened plane over it stretch past their limit
and break, and the bar splits into two pieces that fall to the floor (where a corner may
chip off). Every few steps the positions go to a
shardmesh server as one frame (the server builds the rest mesh by Delaunay and infers the
breaks from the positions, ``break_stretch``), and the example prints each frame's triangle
count; ``--out DIR`` also writes one PLY per frame.

    /usr/bin/python3 -m venv --system-site-packages .venv
    .venv/bin/pip install --no-build-isolation --no-index ./client/python
    .venv/bin/python client/python/examples/numpy_sim.py            # starts a local server
    .venv/bin/python client/python/examples/numpy_sim.py --server 127.0.0.1:50051 --out out/bar
"""
import argparse
import os
import time

import numpy as np

import shardmesh


def make_bar(nx, ny, nz, seed=0):
    """Rest positions (jittered unit lattice) and springs (pairs closer than 1.8: up to the cube diagonals)."""
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"), -1).reshape(-1, 3)
    rest = g.astype(np.float64) + np.random.default_rng(seed).uniform(-0.1, 0.1, g.shape)
    d = np.linalg.norm(rest[:, None, :] - rest[None, :, :], axis=-1)
    i, j = np.nonzero(np.triu(d < 1.8, 1))
    return rest, np.stack([i, j], 1), d[i, j]


class Bar:
    """Springs (stiffness k, damping c; unit masses), gravity, the floor and the ridge."""

    def __init__(self, nx=16, ny=5, nz=5, drop=0.3, ridge=2.5, k=30000.0, c=20.0, limit=0.1, notch=0.003,
                 dt=0.0005):
        self.rest, self.springs, self.length = make_bar(nx, ny, nz)
        # A weak plane across the middle (a notch): springs crossing it break at `notch`.
        mid = (nx - 1) / 2
        xs = self.rest[self.springs, 0]
        self.limit = np.where((xs.min(1) < mid) & (xs.max(1) > mid), notch, limit)
        self.x = self.rest + [0.0, 0.0, ridge + drop]
        self.v = np.zeros_like(self.x)
        self.intact = np.ones(len(self.springs), bool)
        self.k, self.c, self.dt = k, c, dt
        self.ridge, self.mid = ridge, (nx - 1) / 2

    def contact(self, x, v):
        """Penalty forces of the floor (z = 0) and of the ridge, a horizontal cylinder of radius
        1 along y under the bar's middle, with its top at z = ridge."""
        f = np.zeros_like(x)
        below = x[:, 2] < 0
        f[below, 2] = -2e4 * x[below, 2] - 20 * v[below, 2]
        f[below, :2] -= 5 * v[below, :2]  # friction
        r = x[:, [0, 2]] - [self.mid, self.ridge - 1.0]
        dist = np.linalg.norm(r, axis=1)
        inside = dist < 1.0
        n = r[inside] / dist[inside, None]
        vn = np.einsum("ij,ij->i", v[inside][:, [0, 2]], n)
        f[np.ix_(inside, [0, 2])] += (2e4 * (1.0 - dist[inside]) - 20 * vn)[:, None] * n
        return f

    def step(self):
        x, v = self.x, self.v
        i, j = self.springs[self.intact].T
        d = x[j] - x[i]
        L = np.linalg.norm(d, axis=1)
        u = d / L[:, None]
        strain = L / self.length[self.intact] - 1
        f = (self.k * strain + self.c * np.einsum("ij,ij->i", v[j] - v[i], u))[:, None] * u
        n = len(x)
        force = np.stack([np.bincount(i, f[:, a], n) - np.bincount(j, f[:, a], n) for a in range(3)], 1)
        force[:, 2] -= 9.81
        force += self.contact(x, v)
        v += self.dt * force
        x += self.dt * v
        ids = np.flatnonzero(self.intact)
        self.intact[ids[np.abs(strain) > self.limit[ids]]] = False


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--server", help="HOST:PORT of a shardmesh-server (default: start one on loopback)")
    ap.add_argument("--server-binary", help="path of shardmesh-server for the local one")
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--steps-per-frame", type=int, default=160)
    ap.add_argument("--out", help="write frame_NNNNN.ply here")
    a = ap.parse_args()

    bar = Bar()
    if a.out:
        os.makedirs(a.out, exist_ok=True)
    with shardmesh.Session(a.server, bar.rest, break_stretch=0.1, label="numpy_sim example",
                           server_binary=a.server_binary) as session:
        print(f"session {session.id}: {len(bar.rest)} particles, {session.num_tets} tets, "
              f"{len(bar.springs)} springs")

        def positions():
            for k in range(a.frames):
                if k:
                    for _ in range(a.steps_per_frame):
                        bar.step()
                yield bar.x.copy()

        t0 = time.perf_counter()
        # Up to two frames in flight: the simulation runs on while the server meshes.
        for s in session.frames(positions(), window=2):
            pieces = len(set(s.piece.tolist())) if s.piece is not None else None
            print(f"frame {s.frame:3d}: {s.num_triangles:6d} triangles ({int(s.interior.sum()):5d} fracture), "
                  f"{s.num_vertices:6d} vertices, {s.broken_total:5d} bonds broken"
                  + (f", {pieces} pieces" if pieces is not None else ""))
            if a.out:
                s.write(os.path.join(a.out, f"frame_{s.frame:05d}.ply"))
        dt = time.perf_counter() - t0
        print(f"{a.frames} frames in {dt:.2f} s; springs broken in the simulation: {int((~bar.intact).sum())}")


if __name__ == "__main__":
    main()
