"""Sessions on a shardmesh-server: rest particles in, one triangle surface per frame out.

    import numpy as np, shardmesh

    with shardmesh.Session("127.0.0.1:50051", rest, break_stretch=0.1) as s:
        surface = s.frame(positions)          # N x 3 -> Surface (numpy arrays)
        print(surface.vertices.shape, surface.indices.shape)

Wire details: proto/shardmesh.proto and docs/protocol.md; this module follows the C++ client
library (client/lib/Client.cpp): the CreateSession stream (header, chunks, end), frames as
FrameHeader + chunks + FrameEnd, surfaces back as SurfaceHeader + chunks + SurfaceEnd, the
session's credentials as metadata, and resume after a reconnect
(``x-shardmesh-resume-after``: the last frame whose surface this object holds).
"""
from __future__ import annotations

import collections
import queue
import threading
import time
from dataclasses import dataclass
from typing import (Any, Deque, Dict, Iterable, Iterator, List, Optional, Sequence, Tuple, Union)

import grpc
import numpy as np

from . import errors
from .errors import Error, FailedPrecondition, InvalidArgument, Unavailable, from_rpc_error
from .server import LocalServer
from .surface import TOPOLOGY_ARRAYS, Surface, array_name, decode_array

try:
    from . import shardmesh_pb2 as pb
    from . import shardmesh_pb2_grpc as pbg
except ImportError as e:  # a source checkout without the generated stubs
    raise ImportError(
        "shardmesh: the generated gRPC stubs (shardmesh_pb2, shardmesh_pb2_grpc) are missing: "
        "install the package (docs/python.md: pip install --no-build-isolation ./client/python) "
        "or generate them next to the sources with `python3 client/python/setup.py stubs`") from e

#: What a server can be given as: "HOST:PORT", a grpc.Channel, a LocalServer, or None (a
#: LocalServer started for the session and stopped when it closes).
ServerLike = Union[str, grpc.Channel, LocalServer, None]

DEFAULT_CHUNK_BYTES = 1 << 20
#: Codes after which a stream is opened again and resumed (the server dropped or restarted).
RETRYABLE = frozenset({grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.CANCELLED})



def _retryable(e: Error) -> bool:
    # A dropped stream that the server has not let go of yet looks like a second stream.
    return e.code in RETRYABLE or (e.code == grpc.StatusCode.FAILED_PRECONDITION
                                   and "already has a stream attached" in e.message)


_METHODS = {"per_particle": pb.TRANSFORM_PER_PARTICLE, "per_component": pb.TRANSFORM_PER_COMPONENT,
            "translation": pb.TRANSFORM_TRANSLATION}
_F3 = {"six": pb.F3_SIX, "three": pb.F3_THREE}
_OUTPUT = {"indexed": pb.OUTPUT_INDEXED, "soup": pb.OUTPUT_SOUP}
_SELECTION = {"both": pb.SELECT_BOTH, "boundary": pb.SELECT_BOUNDARY, "interior": pb.SELECT_INTERIOR}


def _enum(table: Dict[str, int], value: Union[str, int], what: str) -> int:
    if isinstance(value, str):
        key = value.lower().replace("-", "_")
        if key not in table:
            raise InvalidArgument(f"{what}: {value!r} is not one of {', '.join(table)}")
        return table[key]
    return int(value)


def _chunks(array_id: int, data: Union[bytes, np.ndarray], size: int) -> Iterator[Any]:
    raw = np.frombuffer(data, np.uint8) if isinstance(data, bytes) else \
        np.ascontiguousarray(data).reshape(-1).view(np.uint8)
    for off in range(0, raw.size, size):
        yield pb.Chunk(array=array_id, offset=off, data=raw[off:off + size].tobytes())


def _channel(address: str, credentials: Optional[grpc.ChannelCredentials]) -> grpc.Channel:
    options = [("grpc.max_receive_message_length", -1), ("grpc.max_send_message_length", -1)]
    host = address.rsplit(":", 1)[0].strip("[]")
    if host in ("localhost", "::1") or host.startswith("127."):
        options.append(("grpc.enable_http_proxy", 0))  # never send loopback traffic to a proxy
    if credentials is not None:
        return grpc.secure_channel(address, credentials, options=options)
    return grpc.insecure_channel(address, options=options)


class _Connection:
    """A channel and stub, plus what this object started (a LocalServer) or opened (a channel)."""

    def __init__(self, server: ServerLike, *, credentials: Optional[grpc.ChannelCredentials] = None,
                 server_binary: Optional[str] = None, server_args: Sequence[str] = ()):
        self.local: Optional[LocalServer] = None
        self.own_local = False
        self.own_channel = False
        if server is None:
            self.local = LocalServer(server_binary, args=server_args)
            self.own_local = True
            server = self.local
        if isinstance(server, LocalServer):
            self.local = self.local or server
            self.address = server.address
            self.channel = _channel(server.address, None)
            self.own_channel = True
        elif isinstance(server, str):
            self.address = server
            self.channel = _channel(server, credentials)
            self.own_channel = True
        elif isinstance(server, grpc.Channel):
            self.address = "<channel>"
            self.channel = server
        else:
            raise TypeError(f"shardmesh: server must be 'HOST:PORT', a grpc.Channel, a LocalServer or None, "
                            f"not {type(server).__name__}")
        self.stub = pbg.ShardmeshStub(self.channel)

    def close(self) -> None:
        if self.own_channel:
            self.channel.close()
        if self.own_local and self.local is not None:
            self.local.close()


def server_stats(server: ServerLike, timeout: Optional[float] = 30.0) -> Any:
    """``GetStats``: the server's limits (``.info``) and totals, a ``ServerStats`` message."""
    c = _Connection(server)
    try:
        return c.stub.GetStats(pb.GetStatsRequest(), timeout=timeout)
    except grpc.RpcError as e:
        raise from_rpc_error(e) from None
    finally:
        c.close()


def list_sessions(server: ServerLike, auth_key: Optional[str] = None, timeout: Optional[float] = 30.0) -> List[Any]:
    """``ListSessions``: the server's sessions (``SessionInfo`` messages; no tokens)."""
    c = _Connection(server)
    md = (("x-shardmesh-auth-key", auth_key),) if auth_key else None
    try:
        return list(c.stub.ListSessions(pb.ListSessionsRequest(), metadata=md, timeout=timeout).sessions)
    except grpc.RpcError as e:
        raise from_rpc_error(e) from None
    finally:
        c.close()


class _Stream:
    """One Stream call: frames go in through a queue; a reader thread turns what comes back into
    events ("surface", Surface) | ("end", None) | ("error", Error) in order."""

    def __init__(self, stub: Any, metadata: Sequence[Tuple[str, str]], motion: Optional[Dict[str, Any]] = None):
        self._motion = motion if motion is not None else {}  # the session's last frame and positions
        self._requests: "queue.Queue[Optional[List[Any]]]" = queue.Queue()
        self.events: "queue.Queue[Tuple[str, Any]]" = queue.Queue()
        self._topology: Dict[str, np.ndarray] = {}  # last topology arrays received on this stream
        self._interior: Optional[np.ndarray] = None
        self.last_frame = -1
        self.call = stub.Stream(self._generate(), metadata=tuple(metadata))
        self._thread = threading.Thread(target=self._read, name="shardmesh-stream", daemon=True)
        self._thread.start()

    def _add_velocity(self, s: Surface, soup: bool) -> None:
        """Sets s.velocity where the server sent none (indexed form): each vertex's position now
        less its position in the session's frame before (vertex ids are append-only, so this is
        the owner's rigid motion), per frame; 0 on a vertex's first frame, as the C++ writers'
        SetVelocity."""
        if "velocity" in s.arrays or soup:
            return  # sent, or soup (no stable vertex ids)
        v = np.zeros_like(s.vertices)
        last = self._motion.get("frame", -1)
        prev = self._motion.get("vertices")
        if prev is not None and last < s.frame and last >= 0:
            k = min(len(prev), len(s.vertices))
            v[:k] = (s.vertices[:k] - prev[:k]) / np.float32(s.frame - last)
        if last < s.frame:
            self._motion["frame"], self._motion["vertices"] = s.frame, s.vertices
        s.arrays["velocity"] = v

    def send(self, messages: List[Any]) -> None:
        self._requests.put(messages)

    def close_writes(self) -> None:
        self._requests.put(None)

    def cancel(self) -> None:
        self.call.cancel()
        self._requests.put(None)
        self._thread.join(timeout=10)

    def join(self, timeout: Optional[float] = None) -> None:
        self._thread.join(timeout)

    def _generate(self) -> Iterator[Any]:
        while True:
            messages = self._requests.get()
            if messages is None:
                return
            yield from messages

    def _read(self) -> None:
        header, arrays = None, {}
        try:
            for m in self.call:
                kind = m.WhichOneof("msg")
                if kind == "header":
                    header, arrays = m.header, {}
                elif kind == "chunk":
                    c = m.chunk
                    buf = arrays.get(c.array)
                    if buf is None:
                        buf = arrays[c.array] = bytearray()
                    if header is None or c.offset != len(buf):
                        raise Error(f"surface stream: chunk of array {c.array} at offset {c.offset} "
                                    f"does not follow the {len(buf)} bytes received", grpc.StatusCode.INTERNAL)
                    buf += c.data
                elif kind == "end":
                    if header is None:
                        raise Error("surface stream: SurfaceEnd without a header", grpc.StatusCode.INTERNAL)
                    s = self._decode(header, arrays)
                    self.last_frame = s.frame
                    self.events.put(("surface", s))
                    header, arrays = None, {}
            self.events.put(("end", None))
        except grpc.RpcError as e:
            self.events.put(("error", from_rpc_error(e)))
        except Error as e:
            self.call.cancel()
            self.events.put(("error", e))
        except Exception as e:  # a decoding bug must not hang the caller
            self.call.cancel()
            self.events.put(("error", Error(f"surface stream: {type(e).__name__}: {e}", grpc.StatusCode.INTERNAL)))

    def _decode(self, h: Any, arrays: Dict[int, bytearray]) -> Surface:
        V, T = int(h.num_vertices), int(h.num_triangles)
        soup = h.form == pb.OUTPUT_SOUP
        topo = soup or h.has_topology
        out: Dict[str, np.ndarray] = {}
        for aid, buf in arrays.items():
            try:
                name = array_name(pb.ArrayId.Name(aid))
            except ValueError:
                name = f"array_{aid}"
            out[name] = decode_array(name, buf, V, T)
        # Empty arrays travel as no chunks at all.
        required = ("vertices", "normals") + (("owner", "flags", "indices") if topo and not soup else
                                              ("owner", "flags") if soup else ())
        for name in required:
            if name not in out and (V if name in ("vertices", "normals", "owner") else T) == 0:
                out[name] = decode_array(name, b"", V, T)
        if "indices" in out:
            out["indices"] = out["indices"].view(np.int32)
        if not topo and not self._topology and V > 0:
            raise Error(f"surface of frame {h.frame}: no topology sent and none received before",
                        grpc.StatusCode.INTERNAL)
        if soup:
            out["indices"] = np.arange(3 * T, dtype=np.int32).reshape(T, 3)
        else:
            # Topology arrays (and piece ids, which also come alone when a piece split) hold until
            # the server sends them again; a new topology replaces them all.
            if topo:
                self._topology = {}
                self._interior = None
            for n in TOPOLOGY_ARRAYS.intersection(out):
                out[n].flags.writeable = False
                self._topology[n] = out[n]
            for n, a in self._topology.items():
                out.setdefault(n, a)
        if soup or self._interior is None:
            flags = out.get("flags")
            interior = (flags & 1).astype(bool) if flags is not None else np.zeros(T, bool)
            if not soup:
                interior.flags.writeable = False
                self._interior = interior
        else:
            interior = self._interior
        for name, shape in (("vertices", (V, 3)), ("normals", (V, 3)), ("owner", (V,)), ("indices", (T, 3))):
            a = out.get(name)
            if a is None or a.shape != shape:
                got = "missing" if a is None else f"shape {a.shape}"
                raise Error(f"surface of frame {h.frame}: {name} {got}, expected {shape}", grpc.StatusCode.INTERNAL)
        t = h.times
        times = {f.name[:-3] if f.name.endswith("_ms") else f.name: getattr(t, f.name) for f in t.DESCRIPTOR.fields}
        surface = Surface(frame=int(h.frame), vertices=out["vertices"], indices=out["indices"],
                          normals=out["normals"], interior=interior, owner=out["owner"],
                          topology_version=int(h.topology_version), has_topology=bool(topo),
                          newly_broken=int(h.newly_broken), broken_total=int(h.broken_total), times=times, arrays=out)
        self._add_velocity(surface, soup)
        return surface


@dataclass
class _Pending:
    frame: int
    positions: np.ndarray
    ids: Optional[np.ndarray]
    broken: np.ndarray


def _as_ids(a: Any, what: str) -> np.ndarray:
    if a is None:
        return np.zeros(0, np.int32)
    x = np.asarray(a)
    if x.size and not np.issubdtype(x.dtype, np.integer):
        raise InvalidArgument(f"{what} must be integers, not {x.dtype}")
    if x.size and (x.min() < -2**31 or x.max() >= 2**31):
        raise InvalidArgument(f"{what}: ids must fit in int32")
    return np.array(x, dtype="<i4").reshape(-1)


class Session:
    """A shardmesh session: the rest mesh of one simulation plus options; frames in, surfaces out.

    Args:
        server: "HOST:PORT", a ``grpc.Channel``, a :class:`LocalServer`, or None to start a local
            shardmesh-server for this session (``server_binary``, ``server_args``), stopped on close.
        rest_positions: N x 3 rest positions (float64 on the wire). With no ``tets`` the server
            builds the rest mesh by Delaunay (carved at ``max_edge``; 0 = its default).
        tets: T x 4 int particle ids (optional). bonds: B x 2 int particle pairs (optional; default
            the mesh edges). cut_t: per-edge cut parameters (with tets only).
        mesh_file: instead of the arrays, the bytes (or path) of a rest-mesh file (docs/cache-format.md).
        break_stretch: > 0 lets the server infer breaks from the positions (a bond breaks when
            its strain or its residual against a rigid fit passes this, relative to its rest
            length); 0 = breaks only from ``newly_broken``.
        method: "per_particle" (the paper), "per_component" or "translation".
        f3: "six" or "three". output: "indexed" or "soup". selection: "both", "boundary", "interior".
        send_rest: also receive rest-space vertex positions (``Surface.rest``).
        label: shown by ListSessions.
        auth_key: the server's access key (--auth-key-file), sent with CreateSession.
        credentials: ``grpc.ssl_channel_credentials(...)`` for a TLS server given as "HOST:PORT".
        chunk_bytes: bytes per Chunk message (the server accepts up to ServerInfo.max_chunk_bytes).
        retries: times a dropped stream is opened again (resuming) before its error is raised.
        timeout: seconds for each unary call and for the create; None = no limit.

    Raises :class:`shardmesh.Error` (``.code``, ``.message``), e.g. InvalidArgument for a bad mesh.
    A Session is used from one thread (its reader thread is internal).
    """

    def __init__(self, server: ServerLike, rest_positions: Any = None, tets: Any = None, bonds: Any = None, *,
                 break_stretch: float = 0.0, method: Union[str, int] = "per_particle", f3: Union[str, int] = "six",
                 output: Union[str, int] = "indexed", selection: Union[str, int] = "both", send_rest: bool = False,
                 label: str = "", max_edge: float = 0.0, cut_t: Any = None, mesh_file: Union[bytes, str, None] = None,
                 auth_key: Optional[str] = None, credentials: Optional[grpc.ChannelCredentials] = None,
                 server_binary: Optional[str] = None, server_args: Sequence[str] = (),
                 chunk_bytes: int = DEFAULT_CHUNK_BYTES, retries: int = 5, timeout: Optional[float] = 60.0,
                 _attach: Optional[Tuple[str, str, int]] = None):
        self._chunk = int(chunk_bytes)
        self._retries = int(retries)
        self._timeout = timeout
        self._stream: Optional[_Stream] = None
        self._pending: Deque[_Pending] = collections.deque()
        self._recovered: List[Surface] = []
        self._next_frame: Optional[int] = None
        self._dropped = False
        self._closed = False
        self._motion: Dict[str, Any] = {}  # the last surface's frame and vertices (velocities)
        self.created: Any = None  #: the SessionCreated reply (``.info``: counts, mesh notes), None when attached
        self._conn = _Connection(server, credentials=credentials, server_binary=server_binary, server_args=server_args)
        try:
            if _attach is not None:
                self.id, self.token, self._last_held = _attach
            else:
                self._create(rest_positions, tets, bonds, cut_t, mesh_file, max_edge, auth_key,
                             pb.SessionOptions(method=_enum(_METHODS, method, "method"), f3=_enum(_F3, f3, "f3"),
                                               output=_enum(_OUTPUT, output, "output"),
                                               selection=_enum(_SELECTION, selection, "selection"),
                                               break_stretch=float(break_stretch), send_rest=bool(send_rest),
                                               label=label))
                self._last_held = -1
        except BaseException:
            self._conn.close()
            raise
        self._md = (("x-shardmesh-session", self.id), ("x-shardmesh-token", self.token))

    # -- creating and attaching -------------------------------------------------------------

    def _create(self, rest: Any, tets: Any, bonds: Any, cut_t: Any, mesh_file: Union[bytes, str, None],
                max_edge: float, auth_key: Optional[str], options: Any) -> None:
        arrays: List[Tuple[int, np.ndarray]] = []
        header = pb.CreateHeader(options=options, max_edge=float(max_edge))
        if mesh_file is not None:
            if rest is not None:
                raise InvalidArgument("give rest_positions or mesh_file, not both")
            data = mesh_file if isinstance(mesh_file, (bytes, bytearray)) else open(mesh_file, "rb").read()
            header.mesh_file_bytes = len(data)
            arrays.append((pb.ARRAY_MESH_FILE, np.frombuffer(bytes(data), np.uint8)))
        else:
            if rest is None:
                raise InvalidArgument("rest_positions (N x 3) or mesh_file is needed")
            X = np.asarray(rest, dtype="<f8")
            if X.ndim != 2 or X.shape[1] != 3:
                raise InvalidArgument(f"rest_positions must be N x 3, not shape {X.shape}")
            header.num_particles = X.shape[0]
            arrays.append((pb.ARRAY_REST_POSITIONS, X))
            if tets is not None:
                t = np.asarray(tets)
                if t.ndim != 2 or t.shape[1] != 4:
                    raise InvalidArgument(f"tets must be T x 4, not shape {t.shape}")
                header.num_tets = t.shape[0]
                arrays.append((pb.ARRAY_TETS, _as_ids(t, "tets").reshape(-1, 4)))
            if bonds is not None:
                b = np.asarray(bonds)
                if b.ndim != 2 or b.shape[1] != 2:
                    raise InvalidArgument(f"bonds must be B x 2, not shape {b.shape}")
                header.num_bonds = b.shape[0]
                arrays.append((pb.ARRAY_BONDS, _as_ids(b, "bonds").reshape(-1, 2)))
            if cut_t is not None:
                c = np.asarray(cut_t, dtype="<f4").reshape(-1)
                header.num_cut_t = c.size
                header.options.has_cut_t = True
                arrays.append((pb.ARRAY_CUT_T, c))

        def messages() -> Iterator[Any]:
            yield pb.CreateMessage(header=header)
            for aid, a in arrays:
                for c in _chunks(aid, a, self._chunk):
                    yield pb.CreateMessage(chunk=c)
            yield pb.CreateMessage(end=pb.CreateEnd())

        md = (("x-shardmesh-auth-key", auth_key),) if auth_key else None
        try:
            created = self._conn.stub.CreateSession(messages(), metadata=md, timeout=self._timeout)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None
        self.created = created
        self.id: str = created.session_id
        self.token: str = created.token

    @classmethod
    def attach(cls, server: ServerLike, session_id: str, token: str, last_received: int = -2, **kwargs: Any) -> "Session":
        """A session created earlier (by another process, or before a restart), by id and token.

        ``last_received``: the last frame whose surface the caller holds (-1: none); the server
        then sends the surfaces after it again (:meth:`recover` returns them). -2 (default):
        unknown, no resend. ``kwargs``: connection arguments of :class:`Session`.
        """
        return cls(server, _attach=(session_id, token, int(last_received)), **kwargs)

    # -- properties ---------------------------------------------------------------------------

    @property
    def address(self) -> str:
        """The server's address ("HOST:PORT"; "<channel>" for a channel given)."""
        return self._conn.address

    @property
    def local_server(self) -> Optional[LocalServer]:
        """The LocalServer this session runs on, if any."""
        return self._conn.local

    @property
    def num_particles(self) -> int:
        return int(self.created.info.num_particles) if self.created else int(self.info().num_particles)

    @property
    def num_tets(self) -> int:
        return int(self.created.info.num_tets) if self.created else int(self.info().num_tets)

    @property
    def last_received(self) -> int:
        """The frame of the last surface this object received (-1: none; -2: unknown)."""
        return self._last_held

    @property
    def pending(self) -> int:
        """Frames submitted whose surfaces have not been returned yet."""
        return len(self._pending)

    @property
    def next_frame(self) -> int:
        """The number the next submitted frame gets."""
        if self._next_frame is None:
            return int(self.info().next_frame)
        return self._next_frame

    def info(self) -> Any:
        """``GetSession``: the session's ``SessionInfo`` (next_frame, broken_bonds, stats, ...)."""
        try:
            return self._conn.stub.GetSession(pb.GetSessionRequest(), metadata=self._md, timeout=self._timeout)
        except grpc.RpcError as e:
            raise from_rpc_error(e) from None

    # -- frames --------------------------------------------------------------------------------

    def frame(self, positions: Any, newly_broken: Any = None, ids: Any = None,
              timeout: Optional[float] = None) -> Surface:
        """Sends one frame and returns its surface.

        Args:
            positions: N x 3 world positions (sent as float32), particle order; or, with ``ids``,
                M x 3 positions of the particles ``ids`` only (the others keep their last ones).
            newly_broken: ids of bonds (indices into the session's bonds) broken in this frame.
            timeout: seconds to wait for the surface (None: no limit).

        Raises InvalidArgument for a bad frame (NaN, wrong count, ids out of range): the session
        is unchanged and the next call goes on with the same frame number.
        """
        if self._pending:
            raise FailedPrecondition(f"frame(): {len(self._pending)} submitted frames have not been received; "
                                     f"call result() for them first")
        self.submit(positions, newly_broken, ids)
        return self.result(timeout)

    def submit(self, positions: Any, newly_broken: Any = None, ids: Any = None) -> int:
        """Sends a frame without waiting for its surface (pipelining); returns its frame number.
        :meth:`result` returns the surfaces in order. The arrays are copied."""
        self._check_open()
        x = np.array(positions, dtype="<f4", copy=True)
        if x.ndim != 2 or x.shape[1] != 3:
            raise InvalidArgument(f"positions must be N x 3, not shape {x.shape}")
        idarr = None
        if ids is not None:
            idarr = _as_ids(ids, "ids")
            if idarr.size != x.shape[0]:
                raise InvalidArgument(f"{idarr.size} ids for {x.shape[0]} positions")
        broken = _as_ids(newly_broken, "newly_broken")
        if self._stream is None:
            self._open_stream()
        assert self._next_frame is not None
        p = _Pending(self._next_frame, x, idarr, broken)
        self._next_frame += 1
        self._pending.append(p)
        assert self._stream is not None
        self._stream.send(self._encode(p))
        return p.frame

    def _encode(self, p: _Pending) -> List[Any]:
        msgs = [pb.FrameIn(header=pb.FrameHeader(frame=p.frame, num_positions=p.positions.shape[0],
                                                 moved_only=p.ids is not None, num_broken=p.broken.size))]
        msgs += [pb.FrameIn(chunk=c) for c in _chunks(pb.ARRAY_POSITIONS, p.positions, self._chunk)]
        if p.ids is not None:
            msgs += [pb.FrameIn(chunk=c) for c in _chunks(pb.ARRAY_POSITION_IDS, p.ids, self._chunk)]
        msgs += [pb.FrameIn(chunk=c) for c in _chunks(pb.ARRAY_BROKEN_BONDS, p.broken, self._chunk)]
        msgs.append(pb.FrameIn(end=pb.FrameEnd()))
        return msgs

    def result(self, timeout: Optional[float] = None) -> Surface:
        """The surface of the oldest submitted frame, waiting for it (``timeout`` s; None: no
        limit). A dropped stream is opened again (up to ``retries`` times) and resumed: the
        server sends again the surfaces it served that this object did not get, and the frames
        it did not accept are sent again, so every frame's surface comes exactly once.

        Raises the call's :class:`Error` otherwise; then the submitted frames the server did
        not accept are dropped (``error.dropped_frames``) and the next frame goes on from the
        session's next_frame.
        """
        self._check_open()
        if not self._pending:
            raise FailedPrecondition("result(): no frame submitted")
        deadline = None if timeout is None else time.monotonic() + timeout
        attempts = 0
        while True:
            if self._stream is None:
                try:
                    self._open_stream()
                except Error as e:
                    if _retryable(e) and attempts < self._retries:
                        attempts += 1
                        time.sleep(min(2.0, 0.1 * 2 ** attempts))
                        continue
                    raise
            assert self._stream is not None
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                kind, value = self._stream.events.get(timeout=wait)
            except queue.Empty:
                raise errors.DeadlineExceeded(f"no surface for frame {self._pending[0].frame} within {timeout} s") from None
            if kind == "surface":
                s: Surface = value
                if s.frame <= self._last_held:
                    continue  # already held
                if s.frame < self._pending[0].frame:  # resent, from before this object's frames
                    self._recovered.append(s)
                    self._last_held = s.frame
                    continue
                if s.frame != self._pending[0].frame:
                    raise Error(f"surface of frame {s.frame} came while frame {self._pending[0].frame} was expected",
                                grpc.StatusCode.INTERNAL)
                self._pending.popleft()
                self._last_held = s.frame
                return s
            # The stream ended (normally or with an error) before this frame's surface.
            self._stream.join(timeout=10)
            self._stream = None
            err = value if kind == "error" else Unavailable(
                f"session {self.id}: the stream ended before the surface of frame {self._pending[0].frame}")
            if _retryable(err) and attempts < self._retries:
                attempts += 1
                time.sleep(min(2.0, 0.05 * 2 ** attempts))
                continue
            err.dropped_frames = [p.frame for p in self._pending]
            self._pending.clear()
            self._next_frame = None
            raise err

    def frames(self, positions: Iterable[Any], window: int = 4) -> Iterator[Surface]:
        """Streams many frames, up to ``window`` in flight, yielding their surfaces in order.
        Each item is an N x 3 array, or a tuple (positions, newly_broken)."""
        for item in positions:
            if isinstance(item, tuple):
                self.submit(*item)
            else:
                self.submit(item)
            while len(self._pending) >= max(1, window):
                yield self.result()
        while self._pending:
            yield self.result()

    def recover(self, timeout: Optional[float] = 30.0) -> List[Surface]:
        """After :meth:`attach` with ``last_received=K``: the surfaces of frames K+1 .. the last
        the session served, sent again by the server (the last ``--resend-frames`` it keeps)."""
        self._check_open()
        if self._stream is None:
            self._open_stream()
        assert self._stream is not None
        info = self.info()
        deadline = None if timeout is None else time.monotonic() + timeout
        while self._last_held < int(info.next_frame) - 1 and self._last_held >= -1:
            wait = None if deadline is None else max(0.0, deadline - time.monotonic())
            try:
                kind, value = self._stream.events.get(timeout=wait)
            except queue.Empty:
                raise errors.DeadlineExceeded(f"recover(): no surface after frame {self._last_held} "
                                              f"within {timeout} s") from None
            if kind != "surface":
                self._stream = None
                raise value if kind == "error" else Unavailable("recover(): the stream ended")
            if value.frame > self._last_held:
                self._recovered.append(value)
                self._last_held = value.frame
        out, self._recovered = self._recovered, []
        return out

    # -- streams ---------------------------------------------------------------------------------

    def _open_stream(self) -> None:
        info = self.info()
        # After a drop the server frees the session's stream asynchronously: wait for it (5 s).
        for _ in range(1000):
            if not info.streaming:
                break
            time.sleep(0.005)
            info = self.info()
        nf = int(info.next_frame)
        md = list(self._md)
        if self._last_held >= -1:
            md.append(("x-shardmesh-resume-after", str(self._last_held)))
        if self._pending and self._pending[0].frame > nf:
            raise FailedPrecondition(f"session {self.id} expects frame {nf}, but frames from "
                                     f"{self._pending[0].frame} are waiting to be sent (the server lost frames)")
        stream = _Stream(self._conn.stub, md, self._motion)
        for p in self._pending:
            if p.frame >= nf:  # not accepted before the drop: send again
                stream.send(self._encode(p))
        self._stream = stream
        self._dropped = False
        self._next_frame = self._pending[-1].frame + 1 if self._pending else nf

    def reconnect(self) -> None:
        """Drops the current stream and opens a new one that resumes (see :meth:`result`)."""
        self.drop_stream()
        self._open_stream()

    def drop_stream(self) -> None:
        """Cancels the stream at once, as a lost connection would, forgetting surfaces received
        but not yet returned by :meth:`result`. The next :meth:`result` or :meth:`submit`
        opens a new stream and resumes. For tests of the resume path and for giving up a
        stuck stream."""
        if self._stream is not None:
            self._stream.cancel()
            self._stream = None
            self._dropped = True

    def close(self, delete: bool = True, timeout: float = 30.0) -> None:
        """Ends the stream (waiting up to ``timeout`` s for surfaces still due, which are
        discarded), frees the session on the server (``delete=False`` keeps it for a later
        :meth:`attach`), closes the channel this object opened and stops its LocalServer."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._stream is not None:
                self._stream.close_writes()
                deadline = time.monotonic() + timeout
                try:
                    while True:
                        kind, _ = self._stream.events.get(timeout=max(0.0, deadline - time.monotonic()))
                        if kind != "surface":
                            break
                except queue.Empty:
                    self._stream.cancel()
                self._stream.join(timeout=5)
                self._stream = None
            self._pending.clear()
            if delete:
                try:
                    self._conn.stub.CloseSession(pb.CloseSessionRequest(), metadata=self._md, timeout=self._timeout)
                except grpc.RpcError as e:
                    if e.code() != grpc.StatusCode.NOT_FOUND:
                        raise from_rpc_error(e) from None
        finally:
            self._conn.close()

    def _check_open(self) -> None:
        if self._closed:
            raise FailedPrecondition(f"session {getattr(self, 'id', '?')} is closed")

    def __enter__(self) -> "Session":
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.close()
        else:  # do not hide the error behind one from closing
            try:
                self.close(timeout=5)
            except Exception:
                pass

    def __del__(self) -> None:
        try:
            if self._stream is not None:
                self._stream.cancel()
            if not self._closed:
                self._conn.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        return f"Session({getattr(self, 'id', '?')} on {self._conn.address}, next frame {self._next_frame})"
