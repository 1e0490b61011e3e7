"""A local shardmesh-server as a child process, on a free loopback port.

    with shardmesh.LocalServer() as server:          # finds build/bin/shardmesh-server or PATH
        with shardmesh.Session(server, rest) as s:
            ...

The server listens on 127.0.0.1 with port 0 (it picks a free port and prints it) and is stopped
(SIGTERM, then SIGKILL after ``stop_timeout`` s) by :meth:`LocalServer.close`.
"""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import List, Optional, Sequence

from .errors import Unavailable

SERVER_NAME = "shardmesh-server"


def find_server_binary(binary: Optional[str] = None) -> str:
    """The shardmesh-server to run: ``binary`` if given, else $SHARDMESH_SERVER, else
    ``shardmesh-server`` on PATH, else ``build/bin/shardmesh-server`` under the current folder
    or under the source checkout this package was installed from. Raises FileNotFoundError."""
    if binary:
        path = shutil.which(binary) or binary
        if not (os.path.isfile(path) and os.access(path, os.X_OK)):
            raise FileNotFoundError(f"shardmesh: {binary} is not an executable shardmesh-server")
        return os.path.abspath(path)
    env = os.environ.get("SHARDMESH_SERVER")
    if env:
        return find_server_binary(env)
    found = shutil.which(SERVER_NAME)
    if found:
        return found
    here = os.path.dirname(os.path.abspath(__file__))
    candidates = [os.path.join(os.getcwd(), "build", "bin", SERVER_NAME),
                  # a source checkout: client/python/shardmesh -> build/bin
                  os.path.normpath(os.path.join(here, "..", "..", "..", "build", "bin", SERVER_NAME))]
    for c in candidates:
        if os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    raise FileNotFoundError(
        f"shardmesh: no {SERVER_NAME} found: pass its path, set SHARDMESH_SERVER, put it on PATH, or "
        f"build it (cmake --build build --target shardmesh-server); looked in: {', '.join(candidates)}")


def _die_with_parent() -> None:  # pragma: no cover (runs in the child)
    # Linux: the server gets SIGTERM when the process (thread) that started it dies.
    try:
        import ctypes
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except Exception:
        pass


class LocalServer:
    """Runs ``shardmesh-server --listen 127.0.0.1:0`` as a child process.

    Args:
        binary: path of shardmesh-server (default: see :func:`find_server_binary`).
        threads: worker threads (``--threads``; default the server's: all hardware threads).
        args: further server options, e.g. ``["--backend", "cpu", "--resend-frames", "16"]``.
        log_level: ``--log-level`` (trace|debug|info|warn|error).
        log_file: where the server's log goes (default a temporary file, removed on close; its
            last lines are in the error when the server fails to start).
        startup_timeout: seconds to wait for the server to listen.
        stop_timeout: seconds :meth:`close` waits after SIGTERM before SIGKILL.

    Attributes: ``address`` ("127.0.0.1:PORT"), ``port``, ``process`` (subprocess.Popen).
    """

    def __init__(self, binary: Optional[str] = None, *, threads: Optional[int] = None,
                 args: Sequence[str] = (), log_level: str = "warn", log_file: Optional[str] = None,
                 startup_timeout: float = 30.0, stop_timeout: float = 10.0):
        self.binary = find_server_binary(binary)
        self.stop_timeout = stop_timeout
        cmd: List[str] = [self.binary, "--listen", "127.0.0.1:0", "--log-level", log_level]
        if threads:
            cmd += ["--threads", str(int(threads))]
        cmd += [str(a) for a in args]
        self.command = cmd
        self._own_log = log_file is None
        if log_file is None:
            fd, log_file = tempfile.mkstemp(prefix="shardmesh-server-", suffix=".log")
            os.close(fd)
        self.log_file = log_file
        self._log = open(log_file, "ab")
        self.process = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                        stderr=self._log, preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        self.port: int = 0
        ready = threading.Event()

        def read_stdout() -> None:
            # The first "listening PORT" line gives the port; the rest is drained so the pipe
            # never fills.
            assert self.process.stdout is not None
            for raw in self.process.stdout:
                line = raw.decode("utf-8", "replace").strip()
                if not self.port and line.startswith("listening "):
                    try:
                        self.port = int(line.split()[1])
                    except (IndexError, ValueError):
                        pass
                    ready.set()
            ready.set()

        self._reader = threading.Thread(target=read_stdout, name="shardmesh-server-stdout", daemon=True)
        self._reader.start()
        t0 = time.monotonic()
        while not ready.wait(0.05):
            if time.monotonic() - t0 > startup_timeout:
                self._kill()
                tail = self._log_tail()
                self.close()
                raise Unavailable(f"{self.binary} did not listen within {startup_timeout} s{tail}")
        if not self.port:
            rc = self.process.wait(timeout=stop_timeout)
            tail = self._log_tail()
            self.close()
            raise Unavailable(f"{' '.join(cmd)} exited with status {rc} before listening{tail}")
        self.address = f"127.0.0.1:{self.port}"

    def _log_tail(self, lines: int = 20) -> str:
        try:
            self._log.flush()
            with open(self.log_file, "rb") as f:
                tail = f.read().decode("utf-8", "replace").strip().splitlines()[-lines:]
        except OSError:
            return ""
        return (": " + "\n".join(tail)) if tail else ""

    @property
    def running(self) -> bool:
        return self.process.poll() is None

    def _kill(self) -> None:
        if self.process.poll() is None:
            self.process.kill()
            self.process.wait()

    def close(self) -> Optional[int]:
        """Stops the server (SIGTERM: streams end, in-flight frames finish); returns its exit status."""
        if self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=self.stop_timeout)
            except subprocess.TimeoutExpired:
                self._kill()
        self._reader.join(timeout=5)
        if self.process.stdout:
            self.process.stdout.close()
        if not self._log.closed:
            self._log.close()
            if self._own_log:
                try:
                    os.unlink(self.log_file)
                except OSError:
                    pass
        return self.process.returncode

    stop = close

    def __enter__(self) -> "LocalServer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:
        try:
            if getattr(self, "process", None) is not None and self.process.poll() is None:
                self.close()
        except Exception:
            pass

    def __repr__(self) -> str:
        state = "running" if self.running else f"exited {self.process.returncode}"
        return f"LocalServer({self.address if self.port else '?'}, {state})"
