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
                     stage: str | None = None, _retry: bool = False):
    """Compiled twins of several functions, loaded from one cached library per group.

    ``layout`` maps a group name to ``(names of the functions generated into one C file,
    optimisation flags)``; ``build()`` returns the functions by name and is called only on a
    cache miss (building them can cost more than loading the library). The files are compiled
    concurrently, as many at once as the process has cores. ``key`` names the cache entry: it
    must identify everything the code depends on (the caller hashes the functions' serialisation).
    ``stage`` is the progress message shown while the compiler runs (a cache miss only).

    Returns ``(functions by name, seconds spent compiling)``, or ``(None, seconds)`` when no
    compiler exists or compiling failed (said once): the caller keeps the functions as built.
    """
    import time

    cc = compiler()
    if cc is None:
        if os.environ.get("NLPPLAN_JIT", "1").strip().lower() not in ("0", "false", "no", "off"):
            _say_once("no C compiler found: nlpplan evaluates its functions in CasADi's virtual "
                      "machine (correct, but several times slower); install gcc or set CC")
        return None, 0.0
    folder = cache_dir()
    libs = {group: folder / f"{group}_{key}.so" for group in layout}
    spent = 0.0
    missing = [group for group, lib in libs.items() if not lib.exists()]
    if missing:
        from .. import progress

        if stage:
            progress.update(stage, 0, 1)
        t0 = time.perf_counter()
        try:
            _compile_groups(cc, layout, missing, libs, build())
        except (OSError, subprocess.SubprocessError) as exc:
            _say_once(f"compiling generated C code failed ({exc.__class__.__name__}): nlpplan falls "
                      "back to CasADi's virtual machine (correct, but slower)")
            return None, time.perf_counter() - t0
        finally:
            spent = time.perf_counter() - t0
            _compiling[0] += spent
            if stage:
                progress.update(stage, 1, 1)
    try:
        loaded = {name: ca.external(name, str(libs[group])) for group, (names, _) in layout.items() for name in names}
    except RuntimeError:  # a damaged or foreign library in the cache: rebuild it once
        if not missing and not _retry:
            for lib in libs.values():
                lib.unlink(missing_ok=True)
            functions, more = compiled_library(layout, key, build, stage=stage, _retry=True)
            return functions, spent + more
        _say_once("a compiled library in the nlpplan cache does not load: nlpplan falls back to "
                  f"CasADi's virtual machine (correct, but slower); clear {folder}")
        return None, spent
    return loaded, spent


def _compile_groups(cc: str, layout, missing, libs, functions) -> None:
    """Generate and compile each missing group's C file, as many at once as there are cores."""
    import time

    from ..cores import available_cores

    folder = next(iter(libs.values())).parent
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as tmp:
        commands, done, running = [], [], []
        for group in missing:
            names, flags = layout[group]
            gen = ca.CodeGenerator(f"{group}.c", {"with_header": False})
            for name in names:
                gen.add(functions[name])
            src = Path(tmp) / f"{group}.c"
            src.write_text(gen.dump())
            out = Path(tmp) / libs[group].name
            commands.append(([cc, *flags, "-shared", "-fPIC", "-o", str(out), str(src), "-lm"], out, libs[group]))
        deadline = time.monotonic() + 900
        try:
            while commands or running:
                while commands and len(running) < available_cores():
                    command, out, lib = commands.pop(0)  # largest first: the layout's order
                    with open(f"{out}.err", "wb") as err_file:  # a file: a full pipe would block gcc
                        running.append((subprocess.Popen(command, stdout=subprocess.DEVNULL,
                                                         stderr=err_file), out, lib))
                finished = [job for job in running if job[0].poll() is not None]
                if not finished:  # a free core takes the next file as soon as any compile ends
                    if time.monotonic() > deadline:
                        raise subprocess.TimeoutExpired(cc, 900)
                    time.sleep(0.005)
                    continue
                for job in finished:
                    running.remove(job)
                    proc, out, lib = job
                    err = Path(f"{out}.err").read_bytes()
                    if proc.returncode != 0:
                        last = err.decode(errors="replace").strip().splitlines()[-1:] or ["?"]
                        raise subprocess.CalledProcessError(proc.returncode, cc, stderr=last[0])
                    done.append((out, lib))
        finally:  # never leave a compiler running (a timeout or a failed sibling)
            for proc, _, _ in running:
                proc.kill()
                proc.wait()
        for out, lib in done:  # each library appears whole (a concurrent run never sees half)
            os.replace(out, lib)


def content_key(*parts) -> str:
    """A cache key over ``parts`` (str or bytes; include the flags) plus CasADi's version, the
    platform and the machine architecture (a home folder shared by x86_64 and aarch64 hosts
    must not load the other's libraries)."""
    import platform

    digest = hashlib.sha256()
    for part in (*parts, ca.__version__, sys.platform, platform.machine()):
        digest.update(part.encode() if isinstance(part, str) else part)
    return digest.hexdigest()[:24]
