"""Run a function call beside the main process, on a forked child, to use a second core.

The report's work that does not wait for the methods (the conventional reference and its time
law, the optimisation map) runs beside the solve, and the report's independent parts (the time
laws of several plans, the plots) run two at a time. :func:`start` forks a child that runs
``fn(*args)`` and sends the pickled value back through a pipe; :meth:`Beside.result` collects it.

Nothing depends on where a call ran: the child is a copy of the parent at the fork, so it
computes exactly what the parent would (results are deterministic functions of their inputs),
and whenever the child cannot deliver (not Linux, a single core, the child
raised, crashed or returned something that does not pickle), :meth:`Beside.result` runs the
call in the parent instead. An exception of the call therefore reaches the caller as if the call
had run in line. ``NLPPLAN_SERIAL=1`` runs every call in line (for debugging and for comparing
the two ways in tests).

The child ends with ``os._exit`` (no ``atexit`` handlers, no flush of the parent's buffered
output) and records the warnings it raised; the parent re-issues them when it collects the
result, so a warning is printed once, by the parent, whichever process computed it (a warning
class with a ``reissue(message)`` class method, e.g. the time law's "said once" warning, is
re-issued through it).
"""

from __future__ import annotations

import os
import pickle
import sys
import warnings

from .cores import available_cores


def can_fork() -> bool:
    """True when calls may run on a forked child: Linux, ≥ 2 cores, not disabled.

    Only Linux: on macOS a forked child of a process that loaded the system's frameworks (its
    BLAS among them) may crash, which is why Python's own ``multiprocessing`` spawns there."""
    return sys.platform.startswith("linux") and hasattr(os, "fork") and available_cores() >= 2 \
        and os.environ.get("NLPPLAN_SERIAL", "") in ("", "0")


class Beside:
    """A call running on a forked child (or deferred, when it cannot); see the module."""

    def __init__(self, fn, args: tuple, kwargs: dict, fork: bool):
        self._call = (fn, args, kwargs)
        self._pid = None
        self._read = None
        self._done = False
        self._value = None
        if fork:
            self._fork()

    def _fork(self) -> None:
        read, write = os.pipe()
        try:
            pid = os.fork()
        except OSError:  # out of processes or memory: run in line later
            os.close(read)
            os.close(write)
            return
        if pid == 0:  # the child: compute, send, leave without running the parent's exit code
            os.close(read)
            status = 1
            try:
                fn, args, kwargs = self._call
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    value = fn(*args, **kwargs)
                payload = pickle.dumps((value, [(w.message, w.category) for w in caught]),
                                       protocol=pickle.HIGHEST_PROTOCOL)
                with os.fdopen(write, "wb") as pipe:
                    pipe.write(payload)
                status = 0
            except BaseException:  # noqa: BLE001 - the parent runs the call again in line
                pass
            finally:
                os._exit(status)
        os.close(write)
        self._pid, self._read = pid, read

    def result(self):
        """The call's value (from the child, else computed here); the child's warnings re-issued."""
        if self._done:
            return self._value
        delivered = None
        if self._pid is not None:
            with os.fdopen(self._read, "rb") as pipe:
                data = pipe.read()
            _, status = os.waitpid(self._pid, 0)
            self._pid = None
            if os.WIFEXITED(status) and os.WEXITSTATUS(status) == 0 and data:
                try:
                    delivered = pickle.loads(data)
                except Exception:  # noqa: BLE001 - run in line instead
                    delivered = None
        if delivered is None:
            fn, args, kwargs = self._call
            value = fn(*args, **kwargs)
        else:
            value, said = delivered
            for message, category in said:
                reissue = getattr(category, "reissue", None)
                if reissue is not None:
                    reissue(message)
                else:
                    warnings.warn(message, category, stacklevel=2)
        self._value, self._done = value, True
        self._call = None
        return value

    def cancel(self) -> None:
        """Stop the child (if any) without collecting its result."""
        if self._pid is not None:
            import signal

            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            os.close(self._read)
            self._pid = None
        self._done, self._value, self._call = True, None, None


def start(fn, *args, **kwargs) -> Beside:
    """``fn(*args, **kwargs)`` on a forked child when :func:`can_fork`, else deferred to
    :meth:`Beside.result`. The call must not depend on state the parent changes after the fork."""
    return Beside(fn, args, kwargs, can_fork())


def map_pair(fn, items: list) -> list:
    """``[fn(item) for item in items]`` with every second item on a forked child (in order)."""
    if len(items) < 2 or not can_fork():
        return [fn(item) for item in items]
    odd = start(_each, fn, items[1::2])
    even = [fn(item) for item in items[0::2]]
    rest = odd.result()
    out = []
    for k in range(len(items)):
        out.append(even[k // 2] if k % 2 == 0 else rest[k // 2])
    return out


def _each(fn, items: list) -> list:
    return [fn(item) for item in items]
