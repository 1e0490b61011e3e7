"""One frame's surface as numpy arrays, and small helpers on triangle meshes.

The server sends each surface as named arrays (``ArrayId`` in proto/shardmesh.proto). Every
array id is mapped by its name, ``ARRAY_VERTICES`` -> ``surface.vertices``, so arrays added to
the protocol later appear in :attr:`Surface.arrays` (and as attributes) without a change here;
an array the server did not send is ``None``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Tuple

import numpy as np

# Element type and columns of the arrays whose layout is known. Arrays are per vertex (V rows)
# unless `per` says per triangle ("T"). An array not listed here is decoded by its size:
# 12 bytes per vertex -> float32 V x 3, 4 -> int32 V, 1 per triangle -> uint8 T, 4 -> int32 T,
# anything else the raw bytes (uint8). Add entries to refine a new array's type.
ARRAY_TYPES: Dict[str, Tuple[Any, int, str]] = {
    "vertices": (np.float32, 3, "V"),
    "normals": (np.float32, 3, "V"),
    "owner": (np.int32, 1, "V"),
    "flags": (np.uint8, 1, "T"),
    "indices": (np.uint32, 3, "T"),
    "rest": (np.float32, 3, "V"),
    "velocity": (np.float32, 3, "V"),
    "piece": (np.int32, 1, "V"),
}

# Arrays that depend on the topology only: in the indexed form the server sends them only when
# the topology version changed, and the last ones received on the stream hold until then.
TOPOLOGY_ARRAYS = frozenset({"owner", "flags", "indices", "rest", "piece"})


def array_name(enum_name: str) -> str:
    """``ARRAY_VERTICES`` -> ``vertices``."""
    n = enum_name.lower()
    return n[len("array_"):] if n.startswith("array_") else n


def decode_array(name: str, raw: bytes, num_vertices: int, num_triangles: int) -> np.ndarray:
    """The numpy array of one received array, typed by ARRAY_TYPES or by its size."""
    buf = raw if isinstance(raw, (bytes, bytearray)) else bytes(raw)
    nbytes = len(buf)
    known = ARRAY_TYPES.get(name)
    if known is not None:
        dtype, cols, per = known
        itemsize = np.dtype(dtype).itemsize * cols
        rows = num_vertices if per == "V" else num_triangles
        if nbytes != rows * itemsize:  # sent per the other element (e.g. a per-triangle piece)
            other = num_triangles if per == "V" else num_vertices
            if nbytes == other * itemsize:
                rows = other
            else:
                return np.frombuffer(buf, np.uint8)
        a = np.frombuffer(buf, dtype)
        return a.reshape(rows, cols) if cols > 1 else a
    V, T = num_vertices, num_triangles
    if V and nbytes == 12 * V:
        return np.frombuffer(buf, np.float32).reshape(V, 3)
    if V and nbytes == 4 * V:
        return np.frombuffer(buf, np.int32)
    if T and nbytes == T:
        return np.frombuffer(buf, np.uint8)
    if T and nbytes == 4 * T:
        return np.frombuffer(buf, np.int32)
    return np.frombuffer(buf, np.uint8)


@dataclass
class Surface:
    """One frame's triangle surface.

    Attributes:
        frame: frame number (from 0, per session).
        vertices: V x 3 float32 world positions.
        indices: T x 3 int32 vertex ids, counter-clockwise seen from outside (soup form: 0..3T-1).
        normals: V x 3 float32 unit vertex normals.
        interior: T bool, True for fracture (crack) triangles, False for the original boundary.
        owner: V int32, the particle each vertex follows.
        rest: V x 3 float32 rest-space positions (``send_rest=True``), else None.
        piece: V int32 piece (fragment) ids, when the server sends them (servers since pieces).
        velocity: V x 3 float32, each vertex's rigid motion since the frame before, per frame
            (computed from consecutive surfaces: vertex ids are append-only), 0 on a vertex's
            first frame; None for soup output.
        arrays: every array received, by name (``"vertices"``, ``"flags"``, ...), including
            ones this package does not know yet.
        topology_version: changes only when the mesh's topology changed.
        has_topology: the topology arrays came with this surface (else reused from the last).
        newly_broken, broken_total: bonds broken in this frame / so far.
        times: the server's per-stage milliseconds (assemble, queue, infer, topology, ...).

    Topology arrays (indices, interior, owner, rest, piece) are shared, read-only, between
    surfaces of the same topology version; copy them before changing them.
    """

    frame: int
    vertices: np.ndarray
    indices: np.ndarray
    normals: np.ndarray
    interior: np.ndarray
    owner: np.ndarray
    topology_version: int = 0
    has_topology: bool = True
    newly_broken: int = 0
    broken_total: int = 0
    times: Dict[str, float] = field(default_factory=dict)
    arrays: Dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def rest(self) -> Optional[np.ndarray]:
        return self.arrays.get("rest")

    @property
    def piece(self) -> Optional[np.ndarray]:
        return self.arrays.get("piece")

    @property
    def velocity(self) -> Optional[np.ndarray]:
        return self.arrays.get("velocity")

    def __getattr__(self, name: str) -> Any:
        # Arrays added to the protocol later: surface.<name> (None when not sent).
        if name.startswith("_") or name == "arrays":
            raise AttributeError(name)
        arrays = self.__dict__.get("arrays", {})
        if name in arrays:
            return arrays[name]
        raise AttributeError(f"Surface has no attribute or array {name!r} (arrays: {sorted(arrays)})")

    def get(self, name: str) -> Optional[np.ndarray]:
        """The array ``name`` (e.g. ``"piece"``), or None when the server did not send it."""
        return self.arrays.get(name)

    @property
    def num_triangles(self) -> int:
        return int(self.indices.shape[0])

    @property
    def num_vertices(self) -> int:
        return int(self.vertices.shape[0])

    def triangles(self) -> np.ndarray:
        """T x 3 x 3 float32: the corners of every triangle."""
        return self.vertices[self.indices]

    def closure(self) -> "Closure":
        """Closure of the triangle set on vertex ids (see :func:`closure`)."""
        return closure(self.indices)

    def write(self, path: str) -> None:
        """Writes the surface as .ply (binary, with normals) or .obj, by the path's extension."""
        write_mesh(path, self.vertices, self.indices, self.normals)


@dataclass
class Closure:
    """How closed a triangle set is, on vertex ids.

    ``unmatched``: directed-edge uses (u, v) without an opposite use (v, u): 0 for a closed,
    consistently oriented surface. ``nonmanifold``: undirected edges used by more than two
    triangles (a closed surface can have them where partial cracks meet one edge).
    ``boundary``: undirected edges used by one triangle only.
    """

    edges: int
    unmatched: int
    nonmanifold: int
    boundary: int

    @property
    def closed(self) -> bool:
        """Every directed edge matched by an opposite one."""
        return self.unmatched == 0

    @property
    def two_manifold(self) -> bool:
        """Closed and every edge in exactly two triangles."""
        return self.unmatched == 0 and self.nonmanifold == 0 and self.boundary == 0


def closure(indices: np.ndarray) -> Closure:
    """Edge counts of a T x 3 triangle index array (see :class:`Closure`)."""
    tri = np.asarray(indices, dtype=np.int64).reshape(-1, 3)
    if tri.size == 0:
        return Closure(0, 0, 0, 0)
    u = tri.reshape(-1)
    v = tri[:, [1, 2, 0]].reshape(-1)
    lo, hi = np.minimum(u, v), np.maximum(u, v)
    n = int(max(hi.max(), 0)) + 1
    key = lo * n + hi
    sign = np.where(u < v, 1, -1)
    order = np.argsort(key, kind="stable")
    key, sign = key[order], sign[order]
    starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    uses = np.diff(np.r_[starts, key.size])
    balance = np.add.reduceat(sign, starts)
    return Closure(edges=int(starts.size), unmatched=int(np.abs(balance).sum()),
                   nonmanifold=int((uses > 2).sum()), boundary=int((uses == 1).sum()))


def write_mesh(path: str, vertices: np.ndarray, indices: np.ndarray, normals: Optional[np.ndarray] = None) -> None:
    """Writes a triangle mesh as binary little-endian PLY (.ply) or Wavefront OBJ (.obj)."""
    v = np.ascontiguousarray(vertices, dtype="<f4").reshape(-1, 3)
    f = np.ascontiguousarray(indices, dtype="<i4").reshape(-1, 3)
    ext = os.path.splitext(path)[1].lower()
    if ext == ".obj":
        with open(path, "w", encoding="ascii") as out:
            out.write(f"# shardmesh surface: {len(v)} vertices, {len(f)} triangles\n")
            np.savetxt(out, v, fmt="v %.7g %.7g %.7g")
            if normals is not None:
                np.savetxt(out, np.asarray(normals).reshape(-1, 3), fmt="vn %.6g %.6g %.6g")
                np.savetxt(out, np.repeat(f + 1, 2, axis=1), fmt="f %d//%d %d//%d %d//%d")
            else:
                np.savetxt(out, f + 1, fmt="f %d %d %d")
        return
    if ext != ".ply":
        raise ValueError(f"write_mesh: {path}: the extension must be .ply or .obj")
    has_n = normals is not None
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {len(v)}",
              "property float x", "property float y", "property float z"]
    if has_n:
        header += ["property float nx", "property float ny", "property float nz"]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices", "end_header"]
    vert = np.hstack([v, np.ascontiguousarray(normals, dtype="<f4").reshape(-1, 3)]) if has_n else v
    face = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"] = 3
    face["i"] = f
    with open(path, "wb") as out:
        out.write(("\n".join(header) + "\n").encode("ascii"))
        out.write(np.ascontiguousarray(vert, dtype="<f4").tobytes())
        out.write(face.tobytes())
