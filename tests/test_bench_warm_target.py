"""bench/render.py: the cold-vs-warm section states issue 30's 10,000-point warm target (≤ 2 s)."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # `bench` is a package of the checkout

from bench import render  # noqa: E402


def _row(cache, e2e):
    return {"section": "cache", "cache": cache, "file": "milling_path_10000.toml", "M": 10000, "e2e_s": e2e,
            "compile_s": 0.0, "build_s": 0.2, "solve_s": 1.0, "warm_start_s": 0.5, "process_wall_s": e2e + 1,
            "nit": 6, "objective_um": 298978.53497904, "peak_rss_mb": 430.0, "e2e_runs_s": [e2e] * 3,
            "repeats": 3, "success": True}


@pytest.mark.parametrize("warm, verdict", [(2.0, "met"), (1.5, "met"), (2.01, "not met"), (5.3, "not met")])
def test_the_warm_row_is_judged_against_two_seconds(warm, verdict):
    text = "\n".join(render.cache_section_text({"cache_rows": [_row("cold", 2 * warm), _row("warm", warm)]}))
    assert f"warm solve end to end ≤ 2 s: {verdict})" in text
