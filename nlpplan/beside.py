"""Run a function call beside the main process, on a forked child, to use a second core.

The report's work that does not wait for the methods (the conventional reference and its time
law, the optimisation map) runs beside the solve, each method's time law beside the next
methods, and the plots two at a time. :func:`start` forks a child that runs ``fn(*args)`` and
sends the pickled value back through a pipe; :meth:`Beside.result` collects it.

Nothing depends on where a call ran: the child is a copy of the parent at the fork, so it
computes exactly what the parent would (results are deterministic functions of their inputs),
and whenever the child cannot deliver (not Linux, a single core, a thread of another library
alive in this process, the child raised, crashed or returned something that does not pickle),
:meth:`Beside.result` runs the call in the parent instead. An exception of the call therefore
reaches the caller as if the call had run in line. ``NLPPLAN_SERIAL=1`` runs every call in line
(for debugging and for comparing the two ways in tests); :attr:`Beside.delivered` says whether
the value came from the child.

Fork safety: a forked child has only the forking thread, and a lock another thread held at the
fork stays locked in the child forever. nlpplan's own worker pools are idle between calls and
are forgotten in a child (:mod:`nlpplan.model.point_loops`); a thread of any other library (a
Dask client, a distributed LocalCluster) could hold the import lock or a logging lock, so while
one is alive nothing forks. The child dies with its parent (``PR_SET_PDEATHSIG``), ends with
``os._exit`` (no ``atexit`` handlers, no flush of the parent's buffered output), and a handle
that is dropped without :meth:`~Beside.result` or :meth:`~Beside.cancel` kills and reaps its
child when it is garbage-collected.

Warnings: the child records the warnings it raised, with where they were raised; the parent
re-issues them at their own place and under its own filters (``warnings.warn_explicit`` with
the raising module's registry), so a warning is printed as often as a serial run prints it. A
warning class with a ``reissue(message)`` class method (the time law's "said once" warning) is
re-issued through it.
"""

from __future__ import annotations

import os
import pickle
import signal
import sys
import threading
import warnings
import weakref

from .cores import available_cores

#: Threads of nlpplan's own idle pools (named so) do not block a fork: they hold no lock while
#: they wait, and a child forgets them.
OWN_THREAD_PREFIXES = ("nlpplan-",)


def can_fork() -> bool:
    """True when calls may run on a forked child: Linux, ≥ 2 cores, not disabled, and no
    thread of another library alive in this process.

    Only Linux: on macOS a forked child of a process that loaded the system's frameworks (its
    BLAS among them) may crash, which is why Python's own ``multiprocessing`` spawns there."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and available_cores() >= 2 \
        and os.environ.get("NLPPLAN_SERIAL", "") in ("", "0") and not _foreign_threads()


def _foreign_threads() -> list[str]:
    main = threading.main_thread()
    return [t.name for t in threading.enumerate()
            if t is not main and t is not threading.current_thread()
            and not t.name.startswith(OWN_THREAD_PREFIXES)]


class Beside:
    """A call running on a forked child (or deferred, when it cannot); see the module."""

    def __init__(self, fn, args: tuple, kwargs: dict, fork: bool):
        self._call = (fn, args, kwargs)
        self._child: dict = {}   # pid and read end of the pipe while a child runs
        self._done = False
        self._value = None
        #: True when the value came from the child (False: computed in this process)
        self.delivered = False
        if fork:
            self._fork()
        self._reaper = weakref.finalize(self, _reap, self._child)

    def _fork(self) -> None:
        read, write = os.pipe()
        parent = os.getpid()
        try:
            with warnings.catch_warnings():
                # Python >= 3.12 warns on any fork of a process with native threads (BLAS pools
                # among them); see the module for why these forks are safe
                warnings.filterwarnings("ignore", message=r".*fork\(\) may lead to deadlocks",
                                        category=DeprecationWarning)
                pid = os.fork()
        except OSError:  # out of processes or memory: run in line later
            os.close(read)
            os.close(write)
            return
        if pid == 0:
            os.close(read)
            _run_child(self._call, write, parent)  # never returns
        os.close(write)
        self._child.update(pid=pid, fd=read)

    def result(self):
        """The call's value (from the child, else computed here); the child's warnings re-issued."""
        if self._done:
            return self._value
        delivered = _collect(self._child)
        if delivered is None:
            fn, args, kwargs = self._call
            value = fn(*args, **kwargs)
        else:
            value, said = delivered
            _reissue(said)
            self.delivered = True
        self._value, self._done = value, True
        self._call = None
        return value

    def cancel(self) -> None:
        """Stop the child (if any) without collecting its result; nothing after :meth:`result`."""
        _reap(self._child)
        if not self._done:
            self._done, self._value, self._call = True, None, None


def _run_child(call, write: int, parent: int) -> None:
    """In the child: compute, send, leave without running the parent's exit code."""
    status = 1
    try:
        _die_with(parent)
        fn, args, kwargs = call
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            value = fn(*args, **kwargs)
        said = [(w.message, w.category, w.filename, w.lineno) for w in caught]
        payload = pickle.dumps((value, said), protocol=pickle.HIGHEST_PROTOCOL)
        with os.fdopen(write, "wb") as pipe:
            pipe.write(payload)
        status = 0
    except BaseException:  # noqa: BLE001 - the parent runs the call again in line
        pass
    finally:
        os._exit(status)


def _die_with(parent: int) -> None:
    """Ask Linux to kill this child when its parent ends (``prctl(PR_SET_PDEATHSIG, SIGKILL)``)."""
    try:
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent ended before the request
        os._exit(1)


def _collect(child: dict):
    """Read the child's payload and reap it: ``(value, warnings)`` or None (it did not deliver)."""
    if not child:
        return None
    pid, fd = child.pop("pid"), child.pop("fd")
    data, status = b"", None
    try:
        with os.fdopen(fd, "rb") as pipe:
            data = pipe.read()
        _, status = os.waitpid(pid, 0)
    finally:
        if status is None:  # interrupted while waiting: do not leave the child behind
            _kill(pid)
    if not (os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0 and data):
        return None
    try:
        return pickle.loads(data)
    except Exception:  # noqa: BLE001 - run in line instead
        return None


def _reap(child: dict) -> None:
    if not child:
        return
    pid, fd = child.pop("pid"), child.pop("fd")
    os.close(fd)
    _kill(pid)


def _kill(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    try:
        os.waitpid(pid, 0)
    except ChildProcessError:
        pass


def _reissue(said) -> None:
    for message, category, filename, lineno in said:
        reissue = getattr(category, "reissue", None)
        if reissue is not None:
            reissue(message)
            continue
        module = _module_of(filename)
        registry = None if module is None else module.__dict__.setdefault("__warningregistry__", {})
        warnings.warn_explicit(message, category, filename, lineno,
                               module=None if module is None else module.__name__, registry=registry)


def _module_of(filename: str):
    for module in list(sys.modules.values()):
        if getattr(module, "__file__", None) == filename:
            return module
    return None


def start(fn, *args, **kwargs) -> Beside:
    """``fn(*args, **kwargs)`` on a forked child when :func:`can_fork`, else deferred to
    :meth:`Beside.result`. The call must not depend on state the parent changes after the fork."""
    return Beside(fn, args, kwargs, can_fork())


def map_pair(fn, items: list) -> list:
    """``[fn(item) for item in items]`` with every second item on a forked child (in order)."""
    if len(items) < 2 or not can_fork():
        return [fn(item) for item in items]
    odd = start(_each, fn, items[1::2])
    try:
        even = [fn(item) for item in items[0::2]]
    except BaseException:
        odd.cancel()
        raise
    rest = odd.result()
    return [even[k // 2] if k % 2 == 0 else rest[k // 2] for k in range(len(items))]


def _each(fn, items: list) -> list:
    return [fn(item) for item in items]
