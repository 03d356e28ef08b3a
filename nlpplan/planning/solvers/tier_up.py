"""The optimised Hessian and Jacobian, compiled after the process ends, for the next solve.

A default IPOPT solve (``codegen = true``) loads its per-point Hessian and constraint Jacobian
from C compiled at -O0: ~1.3 s to compile, where -O1 takes ~6–11 s and then runs ~3x faster
(``path_nlp.OPTIMISED_HESSIAN``; the same numbers bit for bit). So no solve waits for the -O1
compile: when the cache lacks those files, the process notes it (:func:`leave_for_later`), and
when it ends a detached child compiles them at the lowest CPU priority (:func:`start`), one such
child per cache at a time (a lock file). The next solve of the same structure finds them
(:func:`present`) and uses them; ``PointBlocks.optimised`` and the solution's
``extra["optimised_blocks"]`` say which ran.

With ``NLPPLAN_TIER_UP=0`` the default solve neither uses nor compiles the optimised files
(the test suite's setting, but for its own test of this module). Nothing is compiled after
the process when there is no C compiler,
off Linux, or while a thread of another library is alive (a fork then is not safe, see
:mod:`nlpplan.beside`). The child's output goes nowhere; a failed compile leaves no file, and
the next solve simply runs at -O0 again and tries again.
"""

from __future__ import annotations

import atexit
import os
import sys
import time
from pathlib import Path

#: How many problem structures one process leaves to compile (the first ones it solved).
MAX_PER_PROCESS = 3
#: A lock older than this is a child that died: it no longer blocks the next one (s).
STALE_LOCK_S = 1800.0
LOCK_NAME = "tier-up.lock"

_later: dict[str, tuple] = {}   # key -> (layout, point function)
_registered: list = []


def enabled() -> bool:
    """True unless ``NLPPLAN_TIER_UP=0`` (or false/no/off), a C compiler exists and this is Linux."""
    from ...model.codegen import compiler

    off = os.environ.get("NLPPLAN_TIER_UP", "1").strip().lower() in ("0", "false", "no", "off")
    return not off and sys.platform.startswith("linux") and hasattr(os, "fork") and compiler() is not None


def present(layout, key: str) -> bool:
    """True when every library of ``layout`` under ``key`` is in the cache."""
    from ...model.codegen import cache_dir, compiler

    folder = cache_dir()
    return compiler() is not None and all((folder / f"{group}_{key}.so").exists() for group in layout)


def leave_for_later(layout, key: str, point_nlp) -> None:
    """Note ``layout`` (the optimised files of one structure) for :func:`start` at the end of the process."""
    if not enabled() or key in _later or len(_later) >= MAX_PER_PROCESS:
        return
    _later[key] = (layout, point_nlp)
    if not _registered:
        _registered.append(True)
        atexit.register(start)


def lock_path() -> Path:
    from ...model.codegen import cache_dir

    return cache_dir() / LOCK_NAME


def running() -> bool:
    """True while a tier-up child (of any process) holds this cache's lock."""
    path = lock_path()
    try:
        return time.time() - path.stat().st_mtime < STALE_LOCK_S
    except FileNotFoundError:
        return False


def wait(timeout_s: float = 120.0) -> bool:
    """Until no tier-up child runs on this cache (benchmarks: the warm state a user's second
    command meets); True when none runs any more."""
    end = time.monotonic() + timeout_s
    while running() and time.monotonic() < end:
        time.sleep(0.1)
    return not running()


def start(*, detach: bool = True) -> int | None:
    """Compile what :func:`leave_for_later` noted and the cache still lacks: in a detached child
    (``detach``; returns its pid, None when nothing was started) or here (tests, benchmarks)."""
    from ...beside import _foreign_threads

    jobs = {key: job for key, job in _later.items() if not present(job[0], key)}
    _later.clear()
    if not jobs or not enabled() or (detach and _foreign_threads()):
        return None
    try:
        if not _take_lock():
            return None
    except OSError:  # a cache folder nobody may write to: nothing to compile into
        return None
    if not detach:
        try:
            _compile(jobs)
        finally:
            lock_path().unlink(missing_ok=True)
        return os.getpid()
    try:
        read, write = os.pipe()
        pid = os.fork()
    except OSError:  # out of processes: the next solve runs at -O0 again and tries again
        lock_path().unlink(missing_ok=True)
        return None
    if pid:  # the first child forks the compiler's process and ends at once
        os.close(write)
        with os.fdopen(read, "rb") as pipe:
            grandchild = pipe.read().decode() or "0"
        os.waitpid(pid, 0)
        return int(grandchild) or None
    try:  # first child
        os.close(read)
        os.setsid()   # its own session: no terminal's Ctrl-C, not the parent's process group
        grand = os.fork()
        if grand:
            os.write(write, str(grand).encode())
            os._exit(0)
        os.close(write)
        _detached(jobs)
    finally:
        os._exit(0)


def _take_lock() -> bool:
    path = lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    for _ in range(2):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            if running():
                return False  # another process's child compiles: this one leaves it be
            path.unlink(missing_ok=True)
            continue
        os.write(fd, str(os.getpid()).encode())
        os.close(fd)
        return True
    return False


def _detached(jobs) -> None:
    """In the detached child: lowest priority, no output, compile, release the lock."""
    try:
        os.nice(19)
        null = os.open(os.devnull, os.O_RDWR)
        for fd in (0, 1, 2):
            os.dup2(null, fd)
        # nothing of the parent's stays open (a pipe its caller reads to the end, a socket): a
        # forked child keeps every descriptor, close-on-exec or not
        os.closerange(3, _max_fd())
        _compile(jobs)
    except BaseException:  # noqa: BLE001 - nobody listens; the next solve tries again
        pass
    finally:
        lock_path().unlink(missing_ok=True)


def _max_fd() -> int:
    try:
        return int(os.sysconf("SC_OPEN_MAX"))
    except (ValueError, OSError):
        return 4096


def _compile(jobs) -> None:
    import warnings

    from ...model import point_loops
    from ...model.codegen import compiled_library
    from .path_nlp import _symbolic_blocks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for key, (layout, point_nlp) in jobs.items():
            compiled_library(layout, key, lambda f=point_nlp: _symbolic_blocks(f), append_c=point_loops.LOOP_C)
