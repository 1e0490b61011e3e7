"""Exceptions of the shardmesh package: one class per gRPC status code the service uses.

Every error a call returns is raised as a :class:`Error` (or a subclass named after its status
code) carrying ``code`` (a :class:`grpc.StatusCode`) and ``message`` (the server's message,
which names what was wrong: the frame, the particle, the option)::

    try:
        session.frame(positions)
    except shardmesh.InvalidArgument as e:      # or: except shardmesh.Error as e
        print(e.code.name, e.message)           # INVALID_ARGUMENT frame 3: particle 17 ...
"""
from __future__ import annotations

from typing import Dict, Optional, Type

import grpc


class Error(Exception):
    """A shardmesh call failed. ``code``: the gRPC status code; ``message``: its details."""

    code: grpc.StatusCode = grpc.StatusCode.UNKNOWN

    def __init__(self, message: str, code: Optional[grpc.StatusCode] = None):
        if code is not None:
            self.code = code
        self.message = message
        super().__init__(f"{self.code.name}: {message}")

    @property
    def code_name(self) -> str:
        """The status code's name, e.g. ``"INVALID_ARGUMENT"``."""
        return self.code.name


class InvalidArgument(Error, ValueError):
    """A bad input: wrong counts, NaN/inf positions, ids out of range, bad options or mesh."""
    code = grpc.StatusCode.INVALID_ARGUMENT


class FailedPrecondition(Error):
    """Frame out of order, a second stream on one session, ..."""
    code = grpc.StatusCode.FAILED_PRECONDITION


class NotFound(Error):
    """Unknown or expired session."""
    code = grpc.StatusCode.NOT_FOUND


class Unauthenticated(Error):
    """Wrong or missing token or access key."""
    code = grpc.StatusCode.UNAUTHENTICATED


class ResourceExhausted(Error):
    """Past the server's limits (particles, tets, sessions, memory, chunk size)."""
    code = grpc.StatusCode.RESOURCE_EXHAUSTED


class OutOfRange(Error):
    """A resume asked for surfaces the server no longer keeps."""
    code = grpc.StatusCode.OUT_OF_RANGE


class Unavailable(Error):
    """The server cannot be reached, or it is shutting down; also a local server that failed."""
    code = grpc.StatusCode.UNAVAILABLE


class DeadlineExceeded(Error):
    """A call timed out (client timeout or the server's stall timeout)."""
    code = grpc.StatusCode.DEADLINE_EXCEEDED


class DataLoss(Error):
    """The server could not persist a frame's state (--state-dir)."""
    code = grpc.StatusCode.DATA_LOSS


class Cancelled(Error):
    """The call was cancelled."""
    code = grpc.StatusCode.CANCELLED


_BY_CODE: Dict[grpc.StatusCode, Type[Error]] = {
    c.code: c for c in (InvalidArgument, FailedPrecondition, NotFound, Unauthenticated, ResourceExhausted,
                        OutOfRange, Unavailable, DeadlineExceeded, DataLoss, Cancelled)
}


def error_for(code: grpc.StatusCode, message: str) -> Error:
    """The exception for a status code and message (a subclass where the code has one)."""
    cls = _BY_CODE.get(code)
    return cls(message) if cls else Error(message, code)


def from_rpc_error(e: grpc.RpcError) -> Error:
    """Converts a gRPC error (from a call or a stream) to the package's exception."""
    code = e.code() if hasattr(e, "code") else None
    code = code or grpc.StatusCode.UNKNOWN
    details = e.details() if hasattr(e, "details") else None
    err = error_for(code, details or str(e) or code.name)
    err.__cause__ = e
    return err
