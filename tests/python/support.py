"""Shared set-up of the Python package tests: the package, the server, the test scenes.

The tests import the installed ``shardmesh`` package (tests/python/run installs it into a
virtual environment first, as docs/python.md says). Run by hand with Debian's Python, where
the package is not installed, they build it into build/python-pkg (pip, offline) first:

    /usr/bin/python3 -m unittest discover -s tests/python -v

The server: $SHARDMESH_SERVER, else build/bin/shardmesh-server.
"""
import importlib
import os
import subprocess
import sys

import numpy as np

ROOT = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))


def _import_shardmesh():
    try:
        return importlib.import_module("shardmesh")
    except ImportError:
        pass
    target = os.path.join(ROOT, "build", "python-pkg")
    subprocess.check_call([sys.executable, "-m", "pip", "install", "--quiet", "--no-build-isolation", "--no-index",
                           "--no-deps", "--upgrade", "--target", target, os.path.join(ROOT, "client", "python")])
    sys.path.insert(0, target)
    return importlib.import_module("shardmesh")


shardmesh = _import_shardmesh()

SERVER = os.environ.get("SHARDMESH_SERVER") or os.path.join(ROOT, "build", "bin", "shardmesh-server")
os.environ["SHARDMESH_SERVER"] = SERVER


def start_server(*args):
    """A LocalServer with 2 worker threads (the CI machine has 2 cores)."""
    return shardmesh.LocalServer(SERVER, threads=2, args=list(args))


def block(n=7, jitter=0.1, seed=0):
    """A jittered n x n x n lattice block of unit spacing (rest positions, float64)."""
    g = np.arange(n, dtype=np.float64)
    rest = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3)
    return rest + np.random.default_rng(seed).uniform(-jitter, jitter, rest.shape)


def split_frames(rest, frames=8):
    """A block whose upper half separates from the lower half from frame 2 on: it rises and
    turns about the vertical axis (both halves rigid)."""
    n = rest[:, 2].max()
    upper = rest[:, 2] > n / 2
    centre = rest[upper].mean(0)
    out = []
    for k in range(frames):
        x = rest.copy()
        s = 0.25 * max(0, k - 1)
        a = 0.15 * s
        c, si = np.cos(a), np.sin(a)
        d = rest[upper] - centre
        x[upper] = centre + np.stack([c * d[:, 0] - si * d[:, 1], si * d[:, 0] + c * d[:, 1], d[:, 2]], -1) + [0, 0, s]
        out.append(x.astype(np.float32))
    return out


def components(indices, num_vertices):
    """Connected components of a triangle set (on vertex ids)."""
    parent = np.arange(num_vertices)

    def find(i):
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for a, b, c in np.asarray(indices):
        for u, v in ((a, b), (b, c)):
            ru, rv = find(u), find(v)
            if ru != rv:
                parent[ru] = rv
    used = np.unique(np.asarray(indices).reshape(-1))
    return len({find(int(i)) for i in used})
