"""Generated C code for the hot per-point functions, cached on disk; a clean fallback without a compiler.

A CasADi function is turned into C (``CodeGenerator``), compiled once with the system C compiler
into a shared library named by the SHA-256 of its serialisation (which encodes robot, tool and
problem structure), and loaded with ``casadi.external``. The whole-path NLP is assembled from
per-point blocks compiled the same way (:func:`compiled_library`, used by
``planning/solvers/path_nlp.py``), so no compile depends on the number of points. A repeated solve therefore pays no build cost.
Where no compiler exists (or ``NLPPLAN_JIT=0``) the function runs in CasADi's virtual machine;
nlpplan says so once.

Cache folder: ``$NLPPLAN_CACHE_DIR``, else ``~/.cache/nlpplan``.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import casadi as ca

#: Part of :func:`compiled`'s cache key (the flags its libraries were built with).
_FLAGS = ["-O2", "-shared", "-fPIC"]
_warned = False
_loaded: dict[str, ca.Function] = {}
#: Seconds this process spent running the C compiler (see :func:`seconds_compiling`).
_compiling = [0.0]


def seconds_compiling() -> float:
    """Seconds this process has spent compiling generated C so far (a clock that only runs
    while the compiler does: the difference over a call is that call's compile time)."""
    return _compiling[0]


def compiler() -> str | None:
    """The C compiler to use, or None (also None when ``NLPPLAN_JIT=0``)."""
    if os.environ.get("NLPPLAN_JIT", "1").strip().lower() in ("0", "false", "no", "off"):
        return None
    for candidate in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if candidate and shutil.which(candidate):
            return shutil.which(candidate)
    return None


def cache_dir() -> Path:
    root = os.environ.get("NLPPLAN_CACHE_DIR")
    return Path(root) if root else Path.home() / ".cache" / "nlpplan"


def library_path(group: str, key: str, folder: Path | None = None) -> Path:
    """The cached shared library of one C file group under ``key`` (in ``folder``, default :func:`cache_dir`)."""
    return Path(folder or cache_dir()) / f"{group}_{key}.so"


def _say_once(message: str) -> None:
    global _warned
    if not _warned:
        warnings.warn(message, RuntimeWarning, stacklevel=3)
        _warned = True


def compiled(fn: ca.Function) -> ca.Function:
    """A compiled twin of ``fn`` with the same inputs/outputs, or ``fn`` itself as fallback.

    A one-file :func:`compiled_library` at ``-O2``, keyed by ``fn``'s serialisation (its
    content: robot, tool, problem structure; cheaper than generating the source to hash it).
    """
    name = fn.name()
    key = content_key(name, fn.serialize(), " ".join(_FLAGS))
    if key in _loaded and compiler() is not None:  # NLPPLAN_JIT=0 since: the VM, as asked
        return _loaded[key]
    functions, _ = compiled_library({name: ((name,), ("-O2",))}, key, lambda: {name: fn},
                                    stage=f"compiling {name} to C (once; cached)")
    if functions is None:
        return fn
    _loaded[key] = functions[name]
    return functions[name]


def compiled_library(layout: dict[str, tuple[tuple[str, ...], tuple[str, ...]]], key: str, build, *,
                     stage: str | None = None, append_c: str = ""):
    """Compiled twins of several functions, loaded from one cached library per group.

    ``layout`` maps a group name to ``(names of the functions generated into one C file,
    optimisation flags)``; ``build()`` returns the functions by name and is called only on a
    cache miss (building them can cost more than loading the library). The files are compiled
    concurrently, as many at once as the process has cores. ``key`` names the cache entry: it
    must identify everything the code depends on (the caller hashes the functions' serialisation).
    ``stage`` is the progress message shown while the compiler runs (a cache miss only).
    ``append_c`` is C code appended to every generated file (``key`` must cover it too).

    Returns ``(functions by name, seconds spent compiling)``, or ``(None, seconds)`` when no
    compiler exists or compiling failed (said once): the caller keeps the functions as built.
    """
    return PendingLibrary(layout, key, build, stage, background=False, append_c=append_c).result()


def start_library(layout, key: str, build, *, stage: str | None = None, append_c: str = "") -> "PendingLibrary":
    """:func:`compiled_library` in two steps: generate the C files and start a compiler for each
    now (every file at once: nobody polls in between), load with :meth:`PendingLibrary.result`
    later, so other work runs while they compile (the compilers are separate processes).
    ``cancel()`` (or the end of the process) stops compilers whose result is no longer wanted."""
    return PendingLibrary(layout, key, build, stage, background=True, append_c=append_c)


class PendingLibrary:
    """A :func:`start_library` in progress (see there)."""

    def __init__(self, layout, key, build, stage, background: bool, append_c: str = ""):
        import time

        self.layout, self.key, self.build, self.stage, self.append_c = layout, key, build, stage, append_c
        self.spent, self._job, self._failed = 0.0, None, False
        self._cc = compiler()
        if self._cc is None:
            if os.environ.get("NLPPLAN_JIT", "1").strip().lower() not in ("0", "false", "no", "off"):
                _say_once("no C compiler found: nlpplan evaluates its functions in CasADi's virtual "
                          "machine (correct, but several times slower); install gcc or set CC")
            return
        self.folder = cache_dir()
        self.libs = {group: library_path(group, key, self.folder) for group in layout}
        self.missing = [group for group, lib in self.libs.items() if not lib.exists()]
        if not self.missing:
            return
        from .. import progress

        if stage:
            progress.update(stage, 0, 1)
        t0 = time.perf_counter()
        try:
            self._job = _CompileJob(self._cc, layout, self.missing, self.libs, build(), all_at_once=background,
                                    append_c=append_c)
            self._job.poll()
        except (OSError, subprocess.SubprocessError) as exc:
            self._fail(exc)
        finally:
            self._clock(time.perf_counter() - t0)

    def _clock(self, seconds: float) -> None:
        self.spent += seconds
        _compiling[0] += seconds

    def _fail(self, exc) -> None:
        if self._job is not None:
            self._job.cancel()
        self._failed = True
        _say_once(f"compiling generated C code failed ({exc.__class__.__name__}): nlpplan falls "
                  "back to CasADi's virtual machine (correct, but slower)")

    def cancel(self) -> None:
        if self._job is not None:
            self._job.cancel()
            self._job = None

    def result(self, _retry: bool = False):
        """``(functions by name, seconds this library's compile kept the caller waiting)``."""
        import time

        if self._cc is None:
            return None, 0.0
        if self._job is not None:
            t0 = time.perf_counter()
            if self.stage:  # say it again: other work's progress has been shown since the start
                from .. import progress

                progress.update(self.stage, 0, 1)
            try:
                self._job.wait()
            except (OSError, subprocess.SubprocessError) as exc:
                self._fail(exc)
            finally:
                self._job = None
                self._clock(time.perf_counter() - t0)
                if self.stage:
                    from .. import progress

                    progress.update(self.stage, 1, 1)
        if self._failed:
            return None, self.spent
        try:
            loaded = {name: ca.external(name, str(self.libs[group]))
                      for group, (names, _) in self.layout.items() for name in names}
        except RuntimeError:  # a damaged or foreign library in the cache: rebuild it once
            if not self.missing and not _retry:
                for lib in self.libs.values():
                    lib.unlink(missing_ok=True)
                again = PendingLibrary(self.layout, self.key, self.build, self.stage, background=False,
                                       append_c=self.append_c)
                functions, more = again.result(_retry=True)
                return functions, self.spent + more
            _say_once("a compiled library in the nlpplan cache does not load: nlpplan falls back to "
                      f"CasADi's virtual machine (correct, but slower); clear {self.folder}")
            return None, self.spent
        return loaded, self.spent

    def library_of(self, name: str) -> Path:
        """The shared library that holds the compiled function ``name`` (after :meth:`result`)."""
        return next(self.libs[group] for group, (names, _) in self.layout.items() if name in names)


class _CompileJob:
    """The C files of the missing groups and their compilers, as many running as there are cores
    (largest first: the layout's order), or all at once. Never leaves a compiler running: a
    failure, a timeout, :meth:`cancel` or the end of the process kills what still runs."""

    TIMEOUT_S = 900

    def __init__(self, cc: str, layout, missing, libs, functions, all_at_once: bool = False, append_c: str = ""):
        import time
        import weakref

        self.cc = cc
        folder = next(iter(libs.values())).parent
        folder.mkdir(parents=True, exist_ok=True)
        self._tmp = tempfile.TemporaryDirectory(dir=folder)
        tmp = self._tmp.name
        self.commands, self.done, self.running = [], [], []
        for group in missing:
            names, flags = layout[group]
            gen = ca.CodeGenerator(f"{group}.c", {"with_header": False})
            for name in names:
                gen.add(functions[name])
            src = Path(tmp) / f"{group}.c"
            src.write_text(gen.dump() + append_c)
            out = Path(tmp) / libs[group].name
            self.commands.append(([cc, *flags, "-shared", "-fPIC", "-o", str(out), str(src), "-lm"], out, libs[group]))
        self.deadline = time.monotonic() + self.TIMEOUT_S
        self.all_at_once = all_at_once
        self._finalizer = weakref.finalize(self, _kill_all, self.running, self._tmp)

    def poll(self) -> bool:
        """Start compilers on free cores and collect finished ones; True when all have ended well."""
        import time

        from ..cores import available_cores

        try:
            while True:
                while self.commands and (self.all_at_once or len(self.running) < available_cores()):
                    command, out, lib = self.commands.pop(0)
                    with open(f"{out}.err", "wb") as err_file:  # a file: a full pipe would block gcc
                        self.running.append((subprocess.Popen(command, stdout=subprocess.DEVNULL,
                                                              stderr=err_file), out, lib))
                finished = [job for job in self.running if job[0].poll() is not None]
                if not finished:
                    if not self.commands and not self.running:
                        return True  # all ended well (however long ago: the caller may poll late)
                    if time.monotonic() > self.deadline:
                        raise subprocess.TimeoutExpired(self.cc, self.TIMEOUT_S)
                    return False
                for job in finished:
                    self.running.remove(job)
                    proc, out, lib = job
                    if proc.returncode != 0:
                        err = Path(f"{out}.err").read_bytes()
                        last = err.decode(errors="replace").strip().splitlines()[-1:] or ["?"]
                        raise subprocess.CalledProcessError(proc.returncode, self.cc, stderr=last[0])
                    self.done.append((out, lib))
        except BaseException:
            self.cancel()
            raise

    def wait(self) -> None:
        """Until every file is compiled; then each library appears whole in the cache (a
        concurrent run never sees half of one)."""
        import time

        while not self.poll():
            time.sleep(0.005)  # a free core takes the next file as soon as any compile ends
        for out, lib in self.done:
            os.replace(out, lib)
        self._finalizer()

    def cancel(self) -> None:
        self._finalizer()


def _kill_all(running: list, tmp) -> None:
    for proc, _, _ in running:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
    running.clear()
    tmp.cleanup()


def content_key(*parts) -> str:
    """A cache key over ``parts`` (str or bytes; include the flags) plus CasADi's version, the
    platform and the machine architecture (a home folder shared by x86_64 and aarch64 hosts
    must not load the other's libraries)."""
    import platform

    digest = hashlib.sha256()
    for part in (*parts, ca.__version__, sys.platform, platform.machine()):
        digest.update(part.encode() if isinstance(part, str) else part)
    return digest.hexdigest()[:24]
