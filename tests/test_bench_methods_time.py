"""bench/runner.py's methods' own time in one command: work borrowed from another method of the
same command counts once (hand-made summaries; the rule of the command rows' ratio)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # `bench` is a package of the checkout
from bench.runner import _methods_time  # noqa: E402


def _summary(ipopt_warm_start_option: str) -> dict:
    return {"methods": {
        "ipopt": {"timings_s": {"warm_start": 0.5, "solve": 0.25, "total": 0.8},
                  "options": {"warm_start": ipopt_warm_start_option}},
        "dp": {"timings_s": {"total": 3.5}, "options": {}},
        "greedy": {"timings_s": {"shared_ladder": 2.9, "total": 3.1}, "options": {}}}}


def test_the_dp_solution_ipopt_was_given_counts_once_its_own_knot_dp_counts():
    # IPOPT started from the DP of the same command: its warm start is that DP's time, already counted
    assert abs(_methods_time(_summary("dp solution given")) - (0.3 + 3.5 + 0.2)) < 1e-12
    # IPOPT's own DP on knots (the 1000-point file: knot_every = 10) is IPOPT's work
    assert abs(_methods_time(_summary("dp")) - (0.8 + 3.5 + 0.2)) < 1e-12
