"""``window_points = "auto"`` (issue 30: "default chosen from the memory at hand"): one NLP while
its estimated memory fits half the memory available, windows otherwise; the choice is the same
solve as the explicit option and says why."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan.errors import ModelError
from nlpplan.planning.solvers import solve
from nlpplan.planning.solvers import window_size as ws
from nlpplan.planning.solvers.options import check_option

ROOT = Path(__file__).resolve().parent.parent
POCKET = ROOT / "problems" / "milling_pocket_corners.toml"


def test_the_threshold_by_hand():
    per = ws.ONE_NLP_BYTES_PER_POINT
    # 100,000 points need 2.8 GB: one NLP with 5.6 GB available (exactly half), windows with less
    assert ws.auto_window_points(100_000, available=2 * 100_000 * per)[0] == 0
    window, why = ws.auto_window_points(100_000, available=2 * 100_000 * per - 1)
    assert window == ws.AUTO_WINDOW_POINTS and "2.8 GB" in why and "window_points = 0" in why
    # a path no longer than a window is one NLP whatever the memory
    assert ws.auto_window_points(ws.AUTO_WINDOW_POINTS, available=0)[0] == 0


def test_available_memory_is_what_the_system_reports():
    room = ws.available_memory()
    meminfo = Path("/proc/meminfo")
    if not meminfo.is_file():
        pytest.skip("no /proc/meminfo")
    line = next(line for line in meminfo.read_text().splitlines() if line.startswith("MemAvailable:"))
    reported = int(line.split()[1]) * 1024
    assert 0 < room <= reported * 1.05   # MemAvailable moves between the two reads


@pytest.mark.parametrize("value, expected", [("auto", "auto"), (0, 0), (2000, 2000)])
def test_the_option_takes_auto_zero_or_a_size(value, expected):
    assert check_option("window_points", value, "auto") == expected


@pytest.mark.parametrize("value", ["big", -1, True, 2.5])
def test_other_values_are_refused_in_one_line(value):
    with pytest.raises(ModelError, match='expected "auto", 0 .one NLP. or a number of points'):
        check_option("window_points", value, "auto")


def test_little_memory_puts_the_path_into_windows_as_the_explicit_option_would(monkeypatch):
    problem = nlpplan.load_problem(POCKET)
    dp = solve(problem, "dp", gamma_step_deg=3.0)
    explicit = solve(problem, "ipopt", warm_solution=dp, window_points=81)
    monkeypatch.setattr(ws, "AUTO_WINDOW_POINTS", 81)
    monkeypatch.setattr(ws, "available_memory", lambda: 2 * problem.n_points * ws.ONE_NLP_BYTES_PER_POINT - 1)
    auto = solve(problem, "ipopt", warm_solution=dp)
    assert len(auto.extra["windows"]) == len(explicit.extra["windows"]) >= 2
    np.testing.assert_array_equal(auto.q, explicit.q)
    assert "windows of 81 points" in auto.message and auto.extra["window_choice"] in auto.message
    # enough memory: one NLP, as window_points = 0
    monkeypatch.setattr(ws, "available_memory", lambda: 2 * problem.n_points * ws.ONE_NLP_BYTES_PER_POINT)
    whole = solve(problem, "ipopt", warm_solution=dp)
    assert "windows" not in whole.extra
    np.testing.assert_array_equal(whole.q, solve(problem, "ipopt", warm_solution=dp, window_points=0).q)
