"""The windowed solve's working memory, traced (issue 30's test: "memory of the window solve
bounded, measured with tracemalloc … on a 200,000-point path against a 100,000-point path").

    python bench/windows_memory.py                       # 100k and 200k points; JSON to bench/windows_memory.json

Each path (``bench/windows_million.py``'s generated copy of ``problems/milling_path_10000.toml``,
windows of 2000 points) is solved in a fresh child process with the Python heap traced
(``tracemalloc``: NumPy's arrays included, CasADi's and IPOPT's own allocations not). For each
phase of the windowed solve (the global warm start, the knots' interpolation, the windows, the
joined plan's re-check) the child records its working memory: the heap's peak during the phase
above what the phase starts and ends with. What the plan itself takes (the joint angles, the
re-check's table) is what a phase ends with, not working memory. The whole process's peak RSS
(``ru_maxrss``, tracing included) is recorded beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "bench"))
from windows_million import problem_text  # noqa: E402  (the same generated path)

#: The child: ``python -c CHILD PROBLEM.toml [CHUNK]`` (CHUNK: the whole-path steps' chunk size,
#: default the library's); prints one JSON line. tests/test_window_memory.py runs it too.
CHILD = r"""
import json, resource, sys, time, tracemalloc
import nlpplan
from nlpplan.planning import motion, verify
from nlpplan.planning.solvers import solve, windows
if len(sys.argv) > 2:
    windows.INTERPOLATE_CHUNK = verify.CHECK_CHUNK = motion.CHECK_CHUNK = int(sys.argv[2])
work, ends = {}, {}
def phase(name):
    real = getattr(windows, name)
    def run(*a, **k):
        start = tracemalloc.get_traced_memory()[0]
        tracemalloc.reset_peak()
        out = real(*a, **k)
        end, peak = tracemalloc.get_traced_memory()
        work[name] = max(work.get(name, 0), peak - max(start, end))
        ends[name] = end
        return out
    setattr(windows, name, run)
for name in ("global_start", "interpolate_knots_chunked", "serial_runner", "finish"):
    # the warm start (the DP on the knots, then interpolated on every point), the windows, the joined plan's re-check
    phase(name)
tracemalloc.start()
t = time.perf_counter()
problem = nlpplan.load_problem(sys.argv[1])
sol = solve(problem, "ipopt")
print(json.dumps({"points": problem.n_points, "windows": len(sol.extra["windows"]), "success": bool(sol.success),
                  "work_bytes": work, "heap_after_bytes": ends, "wall_s": time.perf_counter() - t,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, nargs="+", default=[100000, 200000])
    ap.add_argument("--window", type=int, default=2000)
    ap.add_argument("--out", default=str(ROOT / "bench" / "windows_memory.json"))
    args = ap.parse_args()
    runs = []
    for M in args.points:
        with tempfile.TemporaryDirectory(prefix=f"nlpplan_memory_{M}_") as tmp:
            path = Path(tmp) / f"milling_path_{M}.toml"
            path.write_text(problem_text(M, args.window), encoding="utf-8")
            env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
            out = subprocess.run([sys.executable, "-c", CHILD, str(path)], capture_output=True, text=True, env=env)
            if out.returncode:
                raise SystemExit(f"{M} points: the child failed:\n{out.stderr[-2000:]}")
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
            print(json.dumps(runs[-1]), flush=True)
    data = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "window_points": args.window, "runs": runs}
    Path(args.out).write_text(json.dumps(data, indent=1))
    print(render(data))


def render(data: dict) -> str:
    runs = sorted(data["runs"], key=lambda r: r["points"])
    names = list(runs[0]["work_bytes"])
    lines = [f"Working memory of each phase of the windowed solve (`python bench/windows_memory.py`, {data['date']}; "
             f"windows of {data['window_points']} points; tracemalloc: the heap's peak in the phase above what it "
             "starts and ends with, MB):", "",
             "| points | windows | " + " | ".join(names) + " | heap after the re-check | peak RSS, traced (MB) |",
             "|---" * (len(names) + 4) + "|"]
    for r in runs:
        lines.append(f"| {r['points']:,} | {r['windows']} | " + " | ".join(f"{r['work_bytes'][n] / 2**20:.1f}" for n in names)
                     + f" | {r['heap_after_bytes']['finish'] / 2**20:.1f} | {r['peak_rss_mb']:.0f} |")
    if len(runs) >= 2:
        a, b = runs[0], runs[-1]
        worst = max(b["work_bytes"][n] / max(a["work_bytes"][n], 1) for n in names)
        lines += ["", f"* {b['points']:,} / {a['points']:,} points: the largest ratio of a phase's working memory "
                  f"**{worst:.2f}×** (target < 1.3: {'met' if worst < 1.3 else 'not met'})."]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    main()
