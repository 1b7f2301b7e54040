"""The node processes of one ``antislip run``, forked from one process that imported their modules
once and loaded the lock-step kernels from numba's cache once (:func:`..core.warm.preload`): each
node doing both for itself cost about 1.4 s of CPU, seven times over, before the run could start.

``python -m antislip_ros.nodes.starter REPLY_FD EXECUTABLE...`` imports those node modules, then
reads one request per line on stdin, a JSON list: a node executable and its arguments (those of
``python -m antislip_ros.nodes.EXECUTABLE``). For each it forks a process that becomes that node,
as the executable would run it: a session of its own, SIGTERM should the starter die, stdin from
/dev/null, that command line in ``ps`` (setproctitle). On the pipe REPLY_FD it writes ``started
PID`` per request, then ``ended PID CODE`` as each node ends (CODE as ``Popen.returncode``: minus
the signal that killed it). It exits once stdin is closed and every node has ended. Nothing in it
has started rclpy before a fork. :class:`NodeStarter` is the other end, for :mod:`..graph`.
"""
from __future__ import annotations

import contextlib
import ctypes
import importlib
import json
import os
import select
import signal
import subprocess
import sys
import time
import traceback

from ..core.warm import preload
from . import start
from .start import NODE_MODULE

PR_SET_PDEATHSIG = 1
START_TIMEOUT_S = 120.0
"""Wall time the starter may take to import the node modules and fork a node (a loaded
machine)."""
LOST = "was lost with the node starter"


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """``sig`` when the parent dies (Linux), so no orphan is left."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, sig)


def _exit_code(exc: SystemExit) -> int:
    if exc.code is None or isinstance(exc.code, int):
        return exc.code or 0
    print(exc.code, file=sys.stderr)
    return 1


def _become(argv: list[str], reply_fd: int, starter: int) -> None:
    """In the forked child of the process ``starter``: run the node ``argv`` and end the
    process with its code."""
    code = 1
    try:
        os.setsid()
        die_with_parent()
        if os.getppid() != starter:  # it died before the line above: no signal will come
            code = 128 + signal.SIGTERM
            return
        os.close(reply_fd)
        null = os.open(os.devnull, os.O_RDONLY)
        os.dup2(null, 0)
        os.close(null)
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        module = NODE_MODULE.format(argv[0])
        sys.argv = [module, *argv[1:]]
        with contextlib.suppress(ImportError):
            import setproctitle
            setproctitle.setproctitle(" ".join([sys.executable, "-m", module, *argv[1:]]))
        start.run(argv[0])
        code = 0
    except SystemExit as exc:
        code = _exit_code(exc)
    except BaseException:  # noqa: BLE001 - the node's traceback, as its own process printed it
        traceback.print_exc()
    finally:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):
                stream.flush()
        os._exit(code)


def serve(reply_fd: int, executables: list[str]) -> int:
    """The starter's loop (see the module's text)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the run stops its nodes, not the starter
    for name in executables:  # a module that fails to import fails in its node, with its text
        with contextlib.suppress(Exception):
            importlib.import_module(NODE_MODULE.format(name))
    with contextlib.suppress(Exception):  # a kernel that fails to load fails in its node
        preload()
    reply = os.fdopen(reply_fd, "w", buffering=1)
    for line in sys.stdin:
        argv = json.loads(line)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        starter = os.getpid()
        pid = os.fork()
        if pid == 0:
            _become(argv, reply_fd, starter)
        reply.write(f"started {pid}\n")
    while True:
        try:
            pid, wait_status = os.wait()
        except ChildProcessError:
            return 0
        with contextlib.suppress(BrokenPipeError):
            reply.write(f"ended {pid} {os.waitstatus_to_exitcode(wait_status)}\n")


class NodeStarter:
    """The runner's end of a starter: :meth:`start` a node, and :class:`NodeProcess` per node."""

    def __init__(self, executables, *, env: dict, output) -> None:
        read_fd, write_fd = os.pipe()
        try:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", __name__, str(write_fd), *executables],
                stdin=subprocess.PIPE, stdout=output, stderr=output, env=env, text=True,
                pass_fds=(write_fd,), start_new_session=True, preexec_fn=die_with_parent)
        finally:
            os.close(write_fd)
        self._reply, self._buffer = read_fd, b""
        self._codes: dict[int, int] = {}
        self.gone = False
        """Whether the starter's pipe has closed: every node it forked has ended or is lost."""

    def start(self, argv: list[str]) -> NodeProcess:
        """Fork the node ``argv`` (executable, arguments); a RuntimeError if the starter fails."""
        try:
            self.proc.stdin.write(json.dumps(argv) + "\n")
            self.proc.stdin.flush()
        except BrokenPipeError:
            pass
        deadline = time.monotonic() + START_TIMEOUT_S
        while not self.gone and time.monotonic() < deadline:
            started = self._take(self._line(deadline - time.monotonic()))
            if started is not None:
                return NodeProcess(started, self)
        self.proc.kill()
        raise RuntimeError(f"the node starter {self.ended()} before it started {argv[0]}")

    def done(self) -> None:
        """No more nodes: the starter exits once the last one has ended."""
        with contextlib.suppress(BrokenPipeError, OSError):
            self.proc.stdin.close()

    def ended(self) -> str:
        code = self.proc.poll()
        if code is None:
            return "did not answer"
        return f"was killed by signal {-code}" if code < 0 else f"exited with code {code}"

    def code(self, pid: int, timeout: float = 0.0) -> int | None:
        """The exit code of the node ``pid`` once it has ended, within ``timeout`` seconds."""
        deadline = time.monotonic() + timeout
        while pid not in self._codes and not self.gone:
            line = self._line(max(0.0, deadline - time.monotonic()))
            self._take(line)
            if not line and time.monotonic() >= deadline:
                break
        if pid in self._codes:
            return self._codes[pid]
        return None if not self.gone or _alive(pid) else 1

    def _take(self, line: str) -> int | None:
        """Note an ``ended`` reply; the PID of a ``started`` one."""
        kind, *values = line.split() or [""]
        if kind == "ended":
            self._codes[int(values[0])] = int(values[1])
        return int(values[0]) if kind == "started" else None

    def _line(self, timeout: float) -> str:
        """The next reply line, '' if none came within ``timeout`` seconds."""
        while b"\n" not in self._buffer:
            if self.gone or not select.select([self._reply], [], [], timeout)[0]:
                return ""
            data = os.read(self._reply, 4096)
            if not data:
                self._hang_up()
                with contextlib.suppress(subprocess.TimeoutExpired):
                    self.proc.wait(timeout=1.0)
                return ""
            self._buffer += data
        line, _, self._buffer = self._buffer.partition(b"\n")
        return line.decode().strip()

    def close(self, timeout: float = 2.0) -> None:
        """Wait for the starter to exit (every node has ended), else kill it."""
        self.done()
        try:
            self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        self._hang_up()

    def _hang_up(self) -> None:
        if not self.gone:
            self.gone = True
            os.close(self._reply)


def _alive(pid: int) -> bool:
    """Whether ``pid`` exists and is not a zombie."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as f:
            return f.read().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


class NodeProcess:
    """A node the starter forked, with the part of ``subprocess.Popen`` the graph uses."""

    def __init__(self, pid: int, starter: NodeStarter) -> None:
        self.pid = pid
        self.returncode: int | None = None
        self._starter = starter

    @property
    def lost(self) -> bool:
        """Whether the node ended with its starter gone, its exit code unknown."""
        return self.returncode is not None and self.pid not in self._starter._codes

    def poll(self) -> int | None:
        if self.returncode is None:
            self.returncode = self._starter.code(self.pid)
        return self.returncode

    def wait(self, timeout: float | None = None) -> int:
        end = time.monotonic() + (1e9 if timeout is None else timeout)
        while self.poll() is None:
            if time.monotonic() >= end:
                raise subprocess.TimeoutExpired(f"node {self.pid}", timeout)
            self.returncode = self._starter.code(self.pid, min(0.1, end - time.monotonic()))
        return self.returncode

    def send_signal(self, sig: int) -> None:
        if self.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def kill(self) -> None:
        self.send_signal(signal.SIGKILL)


if __name__ == "__main__":
    sys.exit(serve(int(sys.argv[1]), sys.argv[2:]))
