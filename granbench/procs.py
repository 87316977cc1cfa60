"""Engine processes that never outlive granbench, and a stop that ends them at once.

Engines start in a session of their own (so a terminal's Ctrl-C reaches granbench, not half of
an MPI job), which also means that nothing kills them when granbench dies. Three guards:

- a parent-death signal (Linux prctl PR_SET_PDEATHSIG), set in the child before it execs the
  engine: when the thread that started it dies (granbench or a Dask worker killed, kill -9
  included) the kernel signals the engine. mpirun gets SIGTERM, which it forwards to its
  ranks; every other engine SIGKILL;
- every live engine's process group is in `_LIVE`; each exit path of `wait` (normal end,
  timeout, stop, an exception) kills the whole group, and `request_stop` kills every group;
- `claim_dir` locks a run directory with a lock the engines inherit: while any process of an
  earlier attempt is alive the lock is held and a new attempt takes another directory, so two
  engine processes never write the same directory.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from granbench.errors import GranbenchError

PR_SET_PDEATHSIG = 1
ATTEMPT_DIRS = 8  # a run directory and its alternates while earlier attempts are alive
LOCK_NAME = ".granbench-lock"

_LIVE: dict[int, subprocess.Popen] = {}  # process group id -> its leader
_LIVE_LOCK = threading.Lock()
_STOP = threading.Event()
_HELD = threading.local()  # fds the engines started by this thread inherit (dir locks)
_CPU = threading.local()  # CPU seconds of the engines this thread reaped

try:
    _LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform.startswith("linux") else None
    _PRCTL = _LIBC.prctl if _LIBC is not None else None
except (OSError, AttributeError):  # no prctl: the other two guards remain
    _PRCTL = None


class Stopped(BaseException):
    """The study is stopping: this run was ended, not finished, and must not be recorded.
    A BaseException so that no `except Exception` on the way records it as a failure."""


def _child_setup(sig: int, parent: int):
    prctl = _PRCTL

    def setup() -> None:  # runs in the child between fork and exec: keep it minimal
        if prctl is not None:
            prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the signal was armed
            os._exit(1)

    return setup


def death_signal(argv: list[str]) -> int:
    return signal.SIGTERM if Path(argv[0]).name in ("mpirun", "mpiexec") else signal.SIGKILL


def spawn(argv: list[str], cwd: Path, stdout, stderr, env: dict[str, str] | None = None
          ) -> subprocess.Popen:
    """Start an engine in a new session, armed with the parent-death signal, registered so
    that a stop kills it. Refused once a stop was requested."""
    if _STOP.is_set():
        raise Stopped()
    fds = tuple(getattr(_HELD, "fds", ()))
    with _LIVE_LOCK:  # so that request_stop never misses a process started meanwhile
        proc = subprocess.Popen(argv, cwd=cwd, stdout=stdout, stderr=stderr,
                                stdin=subprocess.DEVNULL, env=env, start_new_session=True,
                                preexec_fn=_child_setup(death_signal(argv), os.getpid()),
                                pass_fds=fds)
        _LIVE[proc.pid] = proc
    if _STOP.is_set():  # a stop that came while it started
        end(proc)
        raise Stopped()
    return proc


def _exited(pid: int) -> bool:
    """Whether the leader exited, without reaping it: until reaped its pid (= the group id)
    cannot be reused, so killing the group afterwards can hit no stranger."""
    try:
        info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
    except ChildProcessError:
        return True
    return info is not None and info.si_pid == pid


def wait(proc: subprocess.Popen, timeout_s: float) -> tuple[int | None, bool]:
    """(return code, timed out). The group is killed on every way out of here; a stop
    raises Stopped."""
    deadline = time.monotonic() + timeout_s
    pause = 0.001
    try:
        while not _exited(proc.pid):
            if _STOP.is_set():
                raise Stopped()
            left = deadline - time.monotonic()
            if left <= 0:
                return None, True
            time.sleep(min(pause, left))
            pause = min(pause * 2, 0.02)
        if _STOP.is_set():  # it may have died of the stop's kill: not an outcome of the run
            raise Stopped()
        end(proc)  # the group's other members killed, then the leader reaped
        return proc.returncode, False
    finally:
        end(proc)


def end(proc: subprocess.Popen) -> None:
    """Kill the process group (children included, e.g. mpirun's ranks), reap, unregister.
    The leader is reaped after the kill (until then its pid, the group id, cannot be reused),
    with its resource usage: the CPU time it and the children it waited for used is added to
    this thread's `cpu_seconds`. A second call does nothing."""
    if proc.returncode is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
        try:
            _pid, status, usage = os.wait4(proc.pid, 0)
            proc.returncode = os.waitstatus_to_exitcode(status)
            _CPU.seconds = cpu_seconds() + usage.ru_utime + usage.ru_stime
        except ChildProcessError:  # reaped elsewhere: no usage to count
            proc.wait()
    with _LIVE_LOCK:
        _LIVE.pop(proc.pid, None)


def cpu_seconds() -> float:
    """CPU seconds (user + system) of the engine processes this thread has reaped: a run's
    CPU time is the difference across it, whatever other threads run meanwhile."""
    return float(getattr(_CPU, "seconds", 0.0))


def live_pids() -> list[int]:
    with _LIVE_LOCK:
        return list(_LIVE)


def kill_live() -> int:
    """Kill every live engine group (also usable on a Dask worker); returns how many."""
    with _LIVE_LOCK:
        pids = list(_LIVE)
        for pid in pids:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(pid, signal.SIGKILL)
    return len(pids)


def request_stop() -> None:
    """Start no engine any more and kill the running ones (safe in a signal handler: no
    lock is awaited there, the kill is retried by each waiting thread)."""
    _STOP.set()
    for pid in list(_LIVE):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pid, signal.SIGKILL)


def stopping() -> bool:
    return _STOP.is_set()


def reset() -> None:
    """After a stopped study (tests and benchmarks run several in one process)."""
    _STOP.clear()


@contextlib.contextmanager
def stop_on_signals() -> Iterator[list[int]]:
    """SIGINT and SIGTERM stop the queue and kill the engines instead of raising; yields the
    list of signals received. Only in the main thread (elsewhere signals cannot be set)."""
    received: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield received
        return

    def handler(signum, _frame) -> None:
        received.append(signum)
        request_stop()

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield received
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@contextlib.contextmanager
def claim_dir(base: Path) -> Iterator[Path]:
    """A run directory no live process uses: `base`, else base.2, base.3, ... Each holds a
    lock file, held by this thread and inherited by every engine it starts, so the lock
    lasts as long as the last process of the attempt. A claimed directory left by a dead
    attempt is emptied first (all but its lock file)."""
    for n in range(1, ATTEMPT_DIRS + 1):
        d = base if n == 1 else base.with_name(f"{base.name}.{n}")
        d.mkdir(parents=True, exist_ok=True)
        fd = os.open(d / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                continue  # an earlier attempt's engine is still alive there
            raise
        try:
            for entry in d.iterdir():
                if entry.name == LOCK_NAME:
                    continue
                if entry.is_dir() and not entry.is_symlink():
                    shutil.rmtree(entry)
                else:
                    entry.unlink()
            held = getattr(_HELD, "fds", [])
            _HELD.fds = [*held, fd]
            try:
                yield d
            finally:
                _HELD.fds = held
        finally:
            os.close(fd)  # the lock goes when the last engine holding it is gone too
        return
    raise GranbenchError(f"{base}: this run's directory and its {ATTEMPT_DIRS - 1} "
                         "alternates are all in use by live processes")
