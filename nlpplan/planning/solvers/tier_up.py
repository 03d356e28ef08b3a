"""The optimised Hessian and Jacobian, compiled after the process ends, for the next solve.

A default IPOPT solve (``codegen = true``) loads its per-point Hessian and constraint Jacobian
from C compiled at -O0: ~1.3 s to compile, where -O1 takes ~6–11 s and then runs ~3x faster
(``path_nlp.OPTIMISED_HESSIAN``; the same numbers bit for bit). So no solve waits for the -O1
compile: when the cache lacks those files, the process notes it (:func:`leave_for_later`), and
when it ends it starts a fresh interpreter at the lowest CPU priority that compiles them
(:func:`start`); the next solve of the same structure finds them (:func:`present`) and uses
them. ``PointBlocks.optimised`` and the solution's ``extra["optimised_blocks"]`` say which ran.

The child is a new process (``subprocess``, its own session, no terminal, none of the parent's
descriptors or memory: a fork would keep the parent's pages — gigabytes after a million-point
solve — and its pipes while it compiles), fed through a file in the cache folder: each
structure's per-point function serialised (CasADi's own exact format) with its cache key and C
file layout. One child per cache folder at a time: the parent takes an exclusive ``flock`` on
``tier-up.lock`` and hands that descriptor to the child, so the lock lives exactly as long as
the child (the kernel drops it when the child ends, however it ends: no stale lock).

With ``NLPPLAN_TIER_UP=0`` the default solve neither uses nor compiles the optimised files
(the test suite's setting, but for its own test of this module). Nothing is started without a
C compiler or off POSIX. The child's output goes nowhere; a failed compile leaves no file
(libraries appear whole, ``model/codegen.py``), and the next solve runs at -O0 and tries again.
Nothing here ever raises at the end of a process.
"""

from __future__ import annotations

import atexit
import os
import subprocess
import sys
import time
from pathlib import Path

#: How many problem structures one process leaves to compile (the first ones it solved).
MAX_PER_PROCESS = 3
LOCK_NAME = "tier-up.lock"

_later: dict[tuple, tuple] = {}   # (cache key, C file groups) -> (layout, per-point function)
_registered: list = []
_children: list = []              # the Popen of each child this process started (kept: no warning)


def enabled() -> bool:
    """True unless ``NLPPLAN_TIER_UP=0`` (or false/no/off), on POSIX with a C compiler."""
    from ...model.codegen import compiler

    off = os.environ.get("NLPPLAN_TIER_UP", "1").strip().lower() in ("0", "false", "no", "off")
    return not off and os.name == "posix" and compiler() is not None


def present(layout, key: str) -> bool:
    """True when every library of ``layout`` under ``key`` is in the cache."""
    from ...model.codegen import compiler, library_path

    return compiler() is not None and all(library_path(group, key).exists() for group in layout)


def leave_for_later(layout, key: str, point_nlp) -> None:
    """Note ``layout`` (the optimised files of one structure) for :func:`start` at the end of the process."""
    tag = (key, tuple(layout))
    if not enabled() or tag in _later or len(_later) >= MAX_PER_PROCESS:
        return
    _later[tag] = (layout, point_nlp)
    if not _registered:
        _registered.append(True)
        atexit.register(start)


def lock_path(folder: Path | None = None) -> Path:
    from ...model.codegen import cache_dir

    return Path(folder or cache_dir()) / LOCK_NAME


def running(folder: Path | None = None) -> bool:
    """True while a tier-up child (of any process) compiles into this cache folder (it holds the lock)."""
    import fcntl

    try:
        fd = os.open(lock_path(folder), os.O_RDONLY)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)   # (and with it the lock, when this call got it)
    return False


def wait(timeout_s: float = 120.0, folder: Path | None = None) -> bool:
    """Until no tier-up child compiles into the cache folder (benchmarks: the warm state a
    user's next command meets); True when none does any more."""
    end = time.monotonic() + timeout_s
    while running(folder) and time.monotonic() < end:
        time.sleep(0.1)
    return not running(folder)


def start(*, detach: bool = True) -> int | None:
    """Compile what :func:`leave_for_later` noted and the cache still lacks: in a child process
    (``detach``; returns its pid) or here (tests, benchmarks; returns this pid). None when
    nothing was started: nothing to do, another child holds the lock, or anything failed."""
    try:
        return _start(detach)
    except Exception:  # noqa: BLE001 - at the end of a process: no traceback; the next solve tries again
        return None


def _start(detach: bool) -> int | None:
    jobs = [(tag[0], layout, fn) for tag, (layout, fn) in _later.items() if not present(layout, tag[0])]
    _later.clear()
    if not jobs or not enabled():
        return None
    fd = _take_lock()
    if fd is None:
        return None   # another process's child compiles into this folder
    try:
        if not detach:
            _compile(jobs)
            return os.getpid()
        return _spawn(jobs, fd)
    finally:
        os.close(fd)  # a child holds its own copy: the lock lives as long as the child


def _take_lock() -> int | None:
    """A descriptor holding the exclusive lock of this cache folder, or None when it is held."""
    import fcntl

    path = lock_path()
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


def _spawn(jobs, fd: int) -> int:
    import pickle
    import tempfile

    from ...model.codegen import cache_dir

    folder = cache_dir()
    handle, name = tempfile.mkstemp(prefix="tier-up-", suffix=".jobs", dir=folder)
    try:
        with os.fdopen(handle, "wb") as out:
            pickle.dump([(key, layout, fn.serialize()) for key, layout, fn in jobs], out)
        env = dict(os.environ, NLPPLAN_CACHE_DIR=str(folder))   # the folder this process used
        proc = subprocess.Popen([sys.executable, "-c", "from nlpplan.planning.solvers.tier_up import main; main()",
                                 name, str(fd)], pass_fds=(fd,), stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True,
                                env=env)
    except BaseException:
        Path(name).unlink(missing_ok=True)
        raise
    _children.append(proc)
    return proc.pid


def main(argv: list[str] | None = None) -> None:
    """The child: lowest priority, read the jobs file (and remove it), compile, end (the
    inherited lock descriptor closes with the process)."""
    import pickle

    argv = sys.argv[1:] if argv is None else argv
    jobs_file = Path(argv[0])
    try:
        os.nice(19)
    except OSError:
        pass
    try:
        import casadi as ca

        jobs = [(key, layout, ca.Function.deserialize(text)) for key, layout, text in pickle.loads(jobs_file.read_bytes())]
    finally:
        jobs_file.unlink(missing_ok=True)
    _compile(jobs)


def _compile(jobs) -> None:
    import warnings

    from ...model import point_loops
    from ...model.codegen import compiled_library
    from .block_functions import symbolic_blocks

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for key, layout, point_nlp in jobs:
            compiled_library(layout, key, lambda f=point_nlp: symbolic_blocks(f), append_c=point_loops.LOOP_C)
