"""The command line through click's test runner: every shipped problem, exit codes, files."""

import json
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from nlpplan.cli import main

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"
CSV_HEAD = ["point", "angle_deg", "q1_deg", "q2_deg", "q3_deg", "q4_deg", "q5_deg", "q6_deg"]


def _small_copy(tmp_path, name, replace=()):
    text = (PROBLEMS / name).read_text()
    for old, new in replace:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    return path


def _solve(args):
    return CliRunner().invoke(main, ["solve", *map(str, args)])


def test_milling_path_all_methods(tmp_path):
    out = tmp_path / "out"
    result = _solve([PROBLEMS / "milling_path.toml", "--out", out])
    assert result.exit_code == 0, result.output
    for method in ("ipopt", "dp", "greedy"):
        assert method in result.output
        frame = pd.read_csv(out / f"{method}.csv")
        assert list(frame.columns[:8]) == CSV_HEAD
        assert {"csf_um", "k_n_N_per_mm", "La", "Lb", "deflection_norm_um"} <= set(frame.columns)
        assert len(frame) == 5
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["methods"]) == {"ipopt", "dp", "greedy"}
    assert summary["problem"]["n_points"] == 5
    assert "milling_path" in summary["problem"]["problem_text"]
    objectives = {m: summary["methods"][m]["objective"]["value_SI"] for m in summary["methods"]}
    assert objectives["ipopt"] <= objectives["dp"] * (1 + 1e-12) <= objectives["greedy"] * (1 + 1e-12)
    for png in ("objective_per_point.png", "angle_sequence.png", "compliance_ellipsoid.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    report = (out / "report.md").read_text()
    assert all(m in report for m in ("ipopt", "dp", "greedy"))
    # the end-of-run table: method, objective, time, status
    assert "objective (µm)" in result.output and "optimal" in result.output


def test_quiet_prints_only_the_table(tmp_path):
    result = _solve([PROBLEMS / "milling_path.toml", "--method", "dp", "--out", tmp_path / "o", "--quiet"])
    assert result.exit_code == 0
    assert "[1/1]" not in result.output
    assert "dp" in result.stdout


def test_bonnet_point(tmp_path):
    out = tmp_path / "bonnet"
    result = _solve([PROBLEMS / "bonnet_point.toml", "--out", out])
    assert result.exit_code == 0, result.output
    summary = json.loads((out / "summary.json").read_text())
    k = {m: summary["methods"][m]["objective"]["k_n_N_per_mm"] for m in ("ipopt", "pso", "grid")}
    assert k["ipopt"] >= k["pso"] * (1 - 1e-9) and k["ipopt"] >= k["grid"] * (1 - 1e-9)
    assert (out / "sweep.csv").exists() and (out / "sweep.png").exists()


@pytest.mark.parametrize("name, replace", [
    ("milling_path_1000.toml", [("points = 1000", "points = 12")]),
    ("milling_path_10000.toml", [("points = 10000", "points = 8")]),
    ("milling_positions.toml", []),
    ("milling_custom_constraint.toml", []),
    ("bonnet_raster.toml", []),
])
def test_other_shipped_problems_small_variants(tmp_path, name, replace):
    path = _small_copy(tmp_path, name, replace)
    out = tmp_path / "out"
    result = _solve([path, "--method", "dp", "--out", out])
    assert result.exit_code == 0, result.output
    assert (out / "dp.csv").exists() and (out / "summary.json").exists()


def test_custom_constraints_hold_in_the_csv(tmp_path):
    out = tmp_path / "out"
    result = _solve([PROBLEMS / "milling_custom_constraint.toml", "--method", "ipopt", "--out", out])
    assert result.exit_code == 0, result.output
    frame = pd.read_csv(out / "ipopt.csv")
    assert (frame["q5_deg"].abs() >= 60 - 1e-6).all()
    assert (frame["deflection_norm_um"] <= 63 + 1e-6).all()


def test_invalid_input_exits_2_without_traceback(tmp_path):
    bad = _small_copy(tmp_path, "milling_path.toml", [("ap_mm = 2", "ap_mm = -2")])
    result = _solve([bad, "--out", tmp_path / "out"])
    assert result.exit_code == 2
    assert "milling_path.toml: milling.ap_mm: must be > 0 mm" in result.output
    assert "Traceback" not in result.output
    assert not (tmp_path / "out").exists()
    result = _solve([PROBLEMS / "milling_path.toml", "--method", "simplex"])
    assert result.exit_code == 2
    result = _solve([tmp_path / "missing.toml"])
    assert result.exit_code == 2 and "file not found" in result.output


def test_method_that_does_not_apply_is_an_input_error(tmp_path):
    result = _solve([PROBLEMS / "milling_path.toml", "--method", "pso", "--out", tmp_path / "o"])
    assert result.exit_code == 2 and "does not apply" in result.output


def test_unreachable_path_exits_1_and_writes_nothing(tmp_path):
    far = _small_copy(tmp_path, "milling_path.toml", [("start_mm = [200, 2000, 1100]", "start_mm = [5200, 2000, 1100]"),
                                                      ("end_mm = [200, 2400, 1100]", "end_mm = [5200, 2400, 1100]")])
    out = tmp_path / "out"
    result = _solve([far, "--out", out])
    assert result.exit_code == 1
    assert "point 0 at (5200.000, 2000.000, 1100.000) mm" in result.output
    assert "Traceback" not in result.output
    assert not out.exists()


def test_rerun_replaces_results_and_report_rebuilds(tmp_path):
    out = tmp_path / "out"
    assert _solve([PROBLEMS / "milling_path.toml", "--out", out]).exit_code == 0
    assert (out / "greedy.csv").exists()
    assert _solve([PROBLEMS / "milling_path.toml", "--method", "dp", "--out", out]).exit_code == 0
    assert not (out / "greedy.csv").exists()  # never mixes runs
    (out / "report.md").unlink()
    result = CliRunner().invoke(main, ["report", str(out)])
    assert result.exit_code == 0, result.output
    assert "dp" in (out / "report.md").read_text()
    result = CliRunner().invoke(main, ["report", str(tmp_path / "nowhere")])
    assert result.exit_code == 2 and "Traceback" not in result.output


def test_help_everywhere():
    for args in ([], ["solve"], ["check"], ["robots"], ["report"]):
        result = CliRunner().invoke(main, [*args, "--help"])
        assert result.exit_code == 0 and "Usage" in result.output


def test_same_inputs_give_byte_identical_csvs(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    for out in (a, b):
        assert _solve([PROBLEMS / "milling_path.toml", "--out", out, "--quiet"]).exit_code == 0
    for method in ("ipopt", "dp", "greedy"):
        assert (a / f"{method}.csv").read_bytes() == (b / f"{method}.csv").read_bytes()
    for out in (tmp_path / "c", tmp_path / "d"):
        assert _solve([PROBLEMS / "bonnet_point.toml", "--out", out, "--quiet"]).exit_code == 0
    for method in ("ipopt", "pso", "grid"):
        assert (tmp_path / "c" / f"{method}.csv").read_bytes() == (tmp_path / "d" / f"{method}.csv").read_bytes()


def test_failed_ipopt_points_to_the_best_checked_answer(tmp_path):
    path = _small_copy(tmp_path, "milling_path.toml", [("[methods.ipopt]\ngamma_step_deg = 1.0",
                                                         "[methods.ipopt]\ngamma_step_deg = 1.0\nmax_iter = 1\nmu_init = 0.1")])
    result = _solve([path, "--out", tmp_path / "out"])
    assert result.exit_code == 1, result.output
    assert "max_iterations" in result.output
    assert "note: ipopt did not succeed; the best checked answer is" in result.output
    assert (tmp_path / "out" / "dp.csv").exists()
