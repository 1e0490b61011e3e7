"""Live LAMMPS runs (e.g. PERI peridynamics) streamed to a shardmesh server as they run.

Every ``every`` steps the atoms' positions (gathered in atom-id order) go to the server as one
frame; the server builds the rest mesh by Delaunay from the positions at the start and infers
the breaks from the positions (``break_stretch``), so no bond list leaves LAMMPS. The surfaces
come back while LAMMPS runs (a ``fix python/invoke`` calls back into Python at the end of the
step), and are collected, written to files, or handed to a callback::

    from lammps import lammps
    import shardmesh.lammps

    lmp = lammps()
    lmp.file("in.peri")                               # set-up only: no `run` in the file
    surfaces = shardmesh.lammps.stream(lmp, steps=1000, every=100, break_stretch=0.0005,
                                       out_dir="surfaces")   # one PLY per frame

The same from a LAMMPS input script run by ``lmp`` (see docs/python.md, "LAMMPS"): a
``python`` command that calls :func:`start` with the LAMMPS pointer, a ``run``, and
:func:`finish`.

Requirements: the ``lammps`` Python module (Debian: python3-lammps and liblammps-dev, which has
the ``liblammps.so`` the module loads), LAMMPS built with the PYTHON package for the callback
(Debian's is; without it :meth:`LiveStream.run` runs in chunks of ``every`` steps instead),
atom ids that are consecutive (``atom_modify map array`` or ``map yes``), a constant number of
atoms, and one MPI rank.
"""
from __future__ import annotations

import itertools
import os
import sys
import time
import traceback
from typing import Any, Callable, Dict, List, Optional

import numpy as np

from .client import ServerLike, Session
from .errors import Error, FailedPrecondition
from .surface import Surface

_counter = itertools.count()
_ACTIVE: Dict[str, "LiveStream"] = {}


def positions(lmp: Any) -> np.ndarray:
    """The positions of all atoms, N x 3 float64, in atom-id order (``gather_atoms``)."""
    n = int(lmp.get_natoms())
    x = lmp.gather_atoms("x", 1, 3)
    if x is None:
        raise FailedPrecondition("LAMMPS could not gather the positions: atom ids must be consecutive and "
                                 "mapped (atom_modify map array)")
    return np.ctypeslib.as_array(x).reshape(n, 3).copy()


class LiveStream:
    """Streams one LAMMPS run's frames to a shardmesh server.

    Args:
        lmp: a ``lammps.lammps`` object, set up (atoms, pair style, fixes) but not yet run.
        server: "HOST:PORT", a grpc.Channel, a LocalServer, or None for a local shardmesh-server
            started for this stream and stopped by :meth:`finish`.
        every: a frame every this many steps (and one at the start, with ``first_frame``).
        break_stretch: the server's break inference threshold (strain relative to the rest
            length; for PERI's PMB a value near its critical stretch s00).
        window: frames in flight; 1 waits in the callback for each frame's surface, so every
            surface is there before the run goes on; more lets LAMMPS run ahead of the server.
        on_surface: called as ``on_surface(surface, step)`` for each surface, in order.
        out_dir: writes ``frame_NNNNN.<fmt>`` there for each surface (fmt "ply" or "obj").
        keep: keep the surfaces in :attr:`surfaces` (False for long runs).
        first_frame: send the positions at the start as frame 0.
        session_options: further :class:`shardmesh.Session` arguments (method, selection,
            max_edge, label, server_binary, server_args, ...).

    After :meth:`finish`: :attr:`surfaces`, :attr:`steps` (the step of each frame),
    :attr:`received_at` (the step LAMMPS was at when each surface arrived), :attr:`seconds`
    (wall time of each surface from send to receive).
    """

    def __init__(self, lmp: Any, server: ServerLike = None, *, every: int = 100, break_stretch: float,
                 window: int = 1, on_surface: Optional[Callable[[Surface, int], None]] = None,
                 out_dir: Optional[str] = None, fmt: str = "ply", keep: bool = True, first_frame: bool = True,
                 **session_options: Any):
        if every < 1:
            raise ValueError("every must be >= 1")
        if fmt not in ("ply", "obj"):
            raise ValueError("fmt must be 'ply' or 'obj'")
        self.lmp = lmp
        self.server = server
        self.every = int(every)
        self.break_stretch = float(break_stretch)
        self.window = max(1, int(window))
        self.on_surface = on_surface
        self.out_dir = out_dir
        self.fmt = fmt
        self.keep = keep
        self.first_frame = first_frame
        self.session_options = session_options
        self.session: Optional[Session] = None
        self.surfaces: List[Surface] = []
        self.steps: List[int] = []
        self.received_at: List[int] = []
        self.seconds: List[float] = []
        self._sent_at: Dict[int, float] = {}
        self._frame_step: Dict[int, int] = {}
        self.num_atoms = 0
        self.error: Optional[BaseException] = None
        self.fix_id = ""
        self._func = ""
        self._finished = False

    # -- set-up -----------------------------------------------------------------------------

    def start(self) -> "LiveStream":
        """Creates the session from the current positions (the rest state), sends frame 0 and
        installs the per-step callback (a ``fix python/invoke``) when LAMMPS has PYTHON."""
        if self.session is not None:
            return self
        lmp = self.lmp
        try:
            ranks = int(lmp.extract_setting("world_size"))
        except Exception:
            ranks = 1
        if ranks > 1:
            raise FailedPrecondition(f"shardmesh.lammps streams from one MPI rank; this run has {ranks}")
        rest = positions(lmp)
        self.num_atoms = rest.shape[0]
        opts = dict(self.session_options)
        opts.setdefault("label", "lammps")
        self.session = Session(self.server, rest, break_stretch=self.break_stretch, **opts)
        if self.out_dir:
            os.makedirs(self.out_dir, exist_ok=True)
        if self.first_frame:
            self._send(rest, self._step())
        if self.has_python:
            n = next(_counter)
            self.fix_id = f"shardmesh_live_{n}"
            self._func = f"_shardmesh_live_{n}"
            # fix python/invoke looks the function up in __main__ (LAMMPS' embedded interpreter,
            # which is this process's when the run is driven from Python).
            import __main__
            setattr(__main__, self._func, self._callback)
            _ACTIVE[self._func] = self
            lmp.command(f"fix {self.fix_id} all python/invoke {self.every} end_of_step {self._func}")
        return self

    @property
    def has_python(self) -> bool:
        """LAMMPS was built with the PYTHON package (fix python/invoke)."""
        try:
            return "PYTHON" in self.lmp.installed_packages
        except Exception:
            return False

    def _step(self) -> int:
        return int(self.lmp.extract_global("ntimestep"))

    # -- frames --------------------------------------------------------------------------------

    def _send(self, x: np.ndarray, step: int) -> None:
        assert self.session is not None
        if x.shape[0] != self.num_atoms:
            raise FailedPrecondition(f"step {step}: {x.shape[0]} atoms, the session has {self.num_atoms} "
                                     f"(atoms lost or added: use shrink-wrapped boundaries, e.g. `boundary s s s`)")
        frame = self.session.submit(x)
        self._frame_step[frame] = step
        self._sent_at[frame] = time.perf_counter()
        while self.session.pending >= self.window:
            self._receive(step)

    def _receive(self, step: int) -> None:
        assert self.session is not None
        s = self.session.result()
        fstep = self._frame_step.pop(s.frame, step)
        self.seconds.append(time.perf_counter() - self._sent_at.pop(s.frame, time.perf_counter()))
        self.steps.append(fstep)
        self.received_at.append(step)
        if self.keep:
            self.surfaces.append(s)
        if self.out_dir:
            s.write(os.path.join(self.out_dir, f"frame_{s.frame:05d}.{self.fmt}"))
        if self.on_surface is not None:
            self.on_surface(s, fstep)

    def _callback(self, ptr: Any = None) -> None:
        # Called by LAMMPS at the end of every `every`-th step. An exception must not reach
        # LAMMPS (without exception support it would exit): it is kept and raised by finish().
        if self.error is not None or self._finished:
            return
        try:
            step = self._step()
            self._send(positions(self.lmp), step)
        except BaseException as e:  # noqa: B902
            self.error = e
            self._traceback = traceback.format_exc()

    def run(self, steps: int) -> None:
        """Runs ``steps`` steps, streaming a frame every ``every`` steps (through the fix; or,
        without LAMMPS' PYTHON package, as runs of ``every`` steps)."""
        self.start()
        if self.fix_id:
            self.lmp.command(f"run {int(steps)}")
        else:
            done, first = 0, True
            while done < steps:
                k = min(self.every, steps - done)
                self.lmp.command(f"run {k}" if first else f"run {k} pre no post no")
                first = False
                done += k
                if self._step() % self.every == 0:
                    self._callback()
        if self.error is not None:
            self._raise()

    def _raise(self) -> None:
        e = self.error
        assert e is not None
        if isinstance(e, Error):
            raise e
        raise RuntimeError(f"shardmesh.lammps callback failed: {e}\n{getattr(self, '_traceback', '')}") from e

    def finish(self) -> List[Surface]:
        """Receives the surfaces still in flight, removes the fix, closes the session (and a
        local server it started); returns the surfaces. Raises an error the callback met."""
        if self._finished:
            return self.surfaces
        self._finished = True
        try:
            if self.fix_id:
                try:
                    self.lmp.command(f"unfix {self.fix_id}")
                except Exception:
                    pass
                import __main__
                if hasattr(__main__, self._func):
                    delattr(__main__, self._func)
                _ACTIVE.pop(self._func, None)
            if self.session is not None and self.error is None:
                step = self._step()
                while self.session.pending:
                    self._receive(step)
        except BaseException as e:
            self.error = self.error or e
        finally:
            if self.session is not None:
                try:
                    self.session.close()
                except Exception as e:
                    self.error = self.error or e
        if self.error is not None:
            self._raise()
        return self.surfaces

    def __enter__(self) -> "LiveStream":
        return self.start()

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.finish()
        else:
            try:
                self.finish()
            except Exception:
                pass


def stream(lmp: Any, steps: int, every: int = 100, server: ServerLike = None, **kwargs: Any) -> List[Surface]:
    """Runs ``steps`` steps of a set-up LAMMPS object, streaming a frame every ``every`` steps to
    ``server`` (None: a local shardmesh-server), and returns the surfaces (see :class:`LiveStream`
    for the keyword arguments; ``break_stretch`` is required)."""
    with LiveStream(lmp, server, every=every, **kwargs) as live:
        live.run(steps)
    return live.surfaces


# -- from a LAMMPS input script (lmp -in in.file) ---------------------------------------------------

_SCRIPT: Optional[LiveStream] = None


def start(ptr: Any, every: int, break_stretch: float, server: Optional[str] = None, **kwargs: Any) -> LiveStream:
    """For input scripts: called by a ``python`` command with ``input 1 SELF`` (the LAMMPS
    pointer); installs the stream; the script's following ``run`` commands stream frames.
    ``server``: "HOST:PORT" or None (a local shardmesh-server). See docs/python.md."""
    global _SCRIPT
    from lammps import lammps  # the LAMMPS object around the running instance
    lmp = lammps(ptr=ptr)
    _SCRIPT = LiveStream(lmp, server, every=every, break_stretch=break_stretch, **kwargs).start()
    return _SCRIPT


def finish(ptr: Any = None) -> List[Surface]:
    """For input scripts: receives the last surfaces and closes the stream started by :func:`start`."""
    global _SCRIPT
    live, _SCRIPT = _SCRIPT, None
    if live is None:
        return []
    try:
        out = live.finish()
    except BaseException as e:
        print(f"shardmesh: {e}", file=sys.stderr)
        raise
    print(f"shardmesh: {len(live.received_at)} surfaces received", file=sys.stderr)
    return out
