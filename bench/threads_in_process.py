"""IPOPT's callback time with 1 and 2 threads, alternating, in one process (issue 20).

    python bench/threads_in_process.py            # 3 rounds on problems/milling_path_10000.toml
    python bench/threads_in_process.py --rounds 5 --file problems/milling_path_1000.toml

`bench/run.py --only threads` measures the same in fresh processes (what the report quotes);
this one shows each callback's share (IPOPT's own ``t_wall_nlp_*`` timers, summed over the
solve's IPOPT runs) and removes process start-up from the comparison. Each round solves once
with ``threads=1`` and once with ``threads=2``, after one untimed solve that loads everything.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.cases import IPOPT_CALLBACKS, _record_ipopt_runs  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--file", default=str(ROOT / "problems" / "milling_path_10000.toml"))
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import nlpplan
    import nlpplan.planning.solvers.ipopt as ipopt_mod

    captured = _record_ipopt_runs(ipopt_mod)
    problem = nlpplan.load_problem(args.file)
    nlpplan.solve(problem, "ipopt", threads=1)  # loads the libraries, builds the functions
    totals = {1: [], 2: []}
    names = [k.removeprefix("t_wall_nlp_") for k in IPOPT_CALLBACKS]
    print(f"{'threads':>7} {'solve (s)':>9} {'callbacks (s)':>13}  " + "  ".join(f"{n:>7}" for n in names))
    for _ in range(args.rounds):
        for threads in (1, 2):
            captured.clear()
            t0 = time.perf_counter()
            nlpplan.solve(problem, "ipopt", threads=threads)
            wall = time.perf_counter() - t0
            parts = [sum(float(run.get(k, 0.0)) for run in captured) for k in IPOPT_CALLBACKS]
            totals[threads].append(sum(parts))
            print(f"{threads:>7} {wall:>9.2f} {sum(parts):>13.3f}  " + "  ".join(f"{v:>7.3f}" for v in parts))
    one, two = statistics.median(totals[1]), statistics.median(totals[2])
    print(f"median callbacks: 1 thread {one:.3f} s, 2 threads {two:.3f} s: {one / two:.2f}x")


if __name__ == "__main__":
    main()
