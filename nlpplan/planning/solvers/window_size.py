"""``[methods.ipopt] window_points = "auto"`` (the default): one NLP while it fits the memory at
hand, windows otherwise (issue 30; docs/windows.md).

One whole-path NLP needs about :data:`ONE_NLP_BYTES_PER_POINT` of memory per CL point (IPOPT's
KKT system and MUMPS' factor of 6 joint angles, 5 pose rows and the bound rows per point;
``results/benchmarks.md`` § 1: 2.78 GB peak at 100,000 points). The path is solved as one NLP
when that estimate stays within :data:`MEMORY_SHARE` of the memory available now (Linux:
``MemAvailable``, lowered by a cgroup's limit when the process runs under one); otherwise in
windows of :data:`AUTO_WINDOW_POINTS` points, whose memory does not grow with the path
(:mod:`.windows`). ``window_points = 0`` always asks for one NLP, a number for that window.
"""

from __future__ import annotations

from pathlib import Path

#: Peak memory of one whole-path NLP per CL point (bytes), measured at 100,000 points.
ONE_NLP_BYTES_PER_POINT = 28_000
#: Share of the available memory one NLP may take before the path goes into windows.
MEMORY_SHARE = 0.5
#: Window size of an automatic windowed solve (the million-point bench's, docs/windows.md).
AUTO_WINDOW_POINTS = 2000
#: What is assumed available where the system does not say (bytes).
UNKNOWN_AVAILABLE = 4 * 2 ** 30


def available_memory() -> int:
    """Bytes this process can still take: ``MemAvailable`` (or free pages), capped by a cgroup."""
    found = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                found.append(int(line.split()[1]) * 1024)
                break
    except (OSError, ValueError, IndexError):
        pass
    if not found:
        try:
            import os

            found.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, ValueError, OSError):
            pass
    cap = _cgroup_room()
    if cap is not None:
        found.append(cap)
    return min(found) if found else UNKNOWN_AVAILABLE


def _cgroup_room() -> int | None:
    """cgroup v2 ``memory.max - memory.current`` of this process's group, or None."""
    try:
        group = Path("/proc/self/cgroup").read_text().strip().splitlines()[-1].split(":", 2)[2]
        root = Path("/sys/fs/cgroup") / group.lstrip("/")
        limit = (root / "memory.max").read_text().strip()
        if limit == "max":
            return None
        return max(0, int(limit) - int((root / "memory.current").read_text().strip()))
    except (OSError, ValueError, IndexError):
        return None


def auto_window_points(n_points: int, available: int | None = None) -> tuple[int, str]:
    """``(window_points, why)`` for a path of ``n_points``: 0 (one NLP) when its estimated
    memory fits :data:`MEMORY_SHARE` of ``available`` bytes (default: :func:`available_memory`),
    else :data:`AUTO_WINDOW_POINTS`; ``why`` says which in one sentence."""
    room = available_memory() if available is None else int(available)
    need = int(n_points) * ONE_NLP_BYTES_PER_POINT
    gb = 1e9
    if need <= MEMORY_SHARE * room or n_points <= AUTO_WINDOW_POINTS:
        return 0, f"one NLP: ~{need / gb:.2g} GB estimated, {room / gb:.3g} GB available"
    return AUTO_WINDOW_POINTS, (f"windows of {AUTO_WINDOW_POINTS} points: one NLP of {n_points} points would "
                                f"need ~{need / gb:.3g} GB, more than {MEMORY_SHARE:.0%} of the "
                                f"{room / gb:.3g} GB available (window_points = 0 forces one NLP)")
