"""shardmesh: render-ready fracture surfaces from particle simulations, numpy in, numpy out.

    import shardmesh
    with shardmesh.Session(None, rest, break_stretch=0.1) as s:   # None: a local server
        surface = s.frame(positions)
        surface.vertices, surface.indices, surface.normals, surface.interior, surface.owner

See docs/python.md. Modules: :mod:`shardmesh.client` (Session), :mod:`shardmesh.server`
(LocalServer), :mod:`shardmesh.surface` (Surface, closure, write_mesh), :mod:`shardmesh.errors`,
:mod:`shardmesh.lammps` (live LAMMPS runs; imported on demand).
"""
from .errors import (Cancelled, DataLoss, DeadlineExceeded, Error, FailedPrecondition, InvalidArgument, NotFound,
                     OutOfRange, ResourceExhausted, Unauthenticated, Unavailable)
from .server import LocalServer, find_server_binary
from .surface import ARRAY_TYPES, Closure, Surface, closure, write_mesh
from .client import Session, list_sessions, server_stats
from . import shardmesh_pb2 as pb

__version__ = "1.0.0"

__all__ = [
    "Session", "LocalServer", "Surface", "Closure", "closure", "write_mesh", "find_server_binary", "list_sessions",
    "server_stats", "ARRAY_TYPES", "pb", "Error", "InvalidArgument", "FailedPrecondition", "NotFound",
    "Unauthenticated", "ResourceExhausted", "OutOfRange", "Unavailable", "DeadlineExceeded", "DataLoss", "Cancelled",
]
