"""Regressions found in review: each test pins behaviour that was once wrong."""

from pathlib import Path

import numpy as np
import pytest

import nlpplan
from nlpplan.planning.problem import CustomConstraint
from conftest import problem_variant
from nlpplan.files.problem_file import load_problem
from nlpplan.planning.verify import check

PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


_variant = problem_variant  # a shipped problem with textual edits (conftest)


def test_polishing_report_projects_on_the_realised_bonnet_axis():
    p = load_problem(PROBLEMS / "bonnet_point.toml")
    comp = p.compiled()
    for alpha in np.radians([0.0, 90.0, 180.0]):
        T = p.target_frames([0], [alpha])[0, 0]
        q = p.robot.ik(T)[0]
        (r,) = comp.evaluate("point_report", q[None, :], comp.parameters[:1])
        from nlpplan.planning.problem import REPORT_COLUMNS as cols

        b = p.robot.fk(q)[:3, 2]  # the bonnet axis is the TCP z column here
        c = p.robot.compliance(q)[:3, :3]
        delta = c @ p.task.forces[0]
        assert r[0, cols.index("deflection_axial")] == pytest.approx(delta @ b, rel=1e-9)
        assert r[0, cols.index("oeo_axial")] == pytest.approx(1 / np.linalg.norm(np.linalg.solve(c, b)), rel=1e-9)


def test_csf_objective_is_rejected_for_polishing(tmp_path):
    path = _variant(tmp_path, "bonnet_point.toml", [('index = "normal_compliance"', 'index = "csf"')])
    with pytest.raises(nlpplan.ConfigError, match="csf"):
        load_problem(path)


def test_dwell_azimuth_zero_follows_the_workpiece_frame(tmp_path):
    path = _variant(tmp_path, "bonnet_point.toml", [("[dwell]", "[workpiece]\nrpy_deg = [0, 0, 90]\n\n[dwell]")])
    p = load_problem(path)
    dwell = p.task.dwell_points[0]
    np.testing.assert_allclose(dwell.alpha_zero, [-1.0, 0.0, 0.0], atol=1e-12)  # workpiece +Y in base
    np.testing.assert_allclose(p.points[0], [0.0, 0.9, 0.34], atol=1e-12)


def test_cl_csv_per_point_conditions_set_the_forces(tmp_path):
    from nlpplan.process.milling import MillingCoefficients, average_forces

    (tmp_path / "path.csv").write_text(
        "x_mm,y_mm,z_mm,i,j,k,ae_mm,feed_mm_per_s\n"
        "200,2000,1100,0,0,1,5,10\n200,2100,1100,0,0,1,1,4\n200,2200,1100,0,0,1,5,10\n")
    text = (PROBLEMS / "milling_path.toml").read_text()
    start = text.index("start_mm")
    end = text.index("\n", text.index("cutter_axis"))
    (tmp_path / "csv.toml").write_text(text[:start] + 'csv = "path.csv"' + text[end:])
    p = load_problem(tmp_path / "csv.toml")
    coeff = MillingCoefficients.from_table3_mean().as_dict()
    want = average_forces(coeff, 3, 0.01, 3000, 0.001, 0.002, 0.004)
    np.testing.assert_allclose(p.task.data["force_feed"][1], want[0], rtol=1e-12)
    assert p.task.data["force_feed"][0] != pytest.approx(p.task.data["force_feed"][1])


def test_milling_positions_defaults_to_csf(tmp_path):
    path = _variant(tmp_path, "milling_positions.toml", [('[objective]\nindex = "csf"\n', "")])
    assert load_problem(path).objective.index == "csf"


def test_recheck_is_relative_for_small_si_bounds():
    p = load_problem(PROBLEMS / "milling_path.toml")
    dp = nlpplan.solve(p, "dp", gamma_step_deg=5.0)
    worst = float(dp.table["csf"].max())
    from dataclasses import replace

    capped = replace(p, custom_constraints=(CustomConstraint("csf_cap", lambda c: c.indices["csf"],
                                                             upper=worst - 0.09e-6),))
    violations, feasible, _, _ = check(capped, dp.q)
    assert violations["csf_cap"] == pytest.approx(0.09e-6, rel=1e-6)
    assert not feasible


def test_recovered_angle_is_never_minus_pi():
    p = load_problem(PROBLEMS / "milling_path.toml")
    T = p.target_frames([0], [-np.pi])[0, 0]
    qs = p.robot.ik(T)
    assert qs
    angles = np.array([p.angle_of(np.tile(q, (p.n_points, 1)))[0] for q in qs])
    assert np.all(angles > -np.pi) and np.allclose(angles, np.pi)


def test_a_narrow_angle_range_still_has_a_grid_angle():
    from nlpplan.planning.ladder import angle_grid

    grid = angle_grid(np.radians(10), np.radians(170), np.radians(175))
    assert grid.size == 1
    with pytest.raises(nlpplan.ModelError):
        angle_grid(0.0)


def test_index_point_argument_is_checked(kuka):
    with pytest.raises(nlpplan.ModelError, match="at: expected"):
        nlpplan.indices.normal_stiffness(kuka, np.zeros(6) + 0.3, [0, 0, 1], at="TCP")


def test_knot_dp_names_real_point_indices():
    from nlpplan.planning.solvers.dp import decimated

    p = load_problem(PROBLEMS / "milling_path_1000.toml")
    sub = decimated(p, 100)
    assert sub.compiled().parameters[3, -1] == 300.0


def test_free_spin_on_a_coaxial_bonnet_warns(tmp_path):
    path = _variant(tmp_path, "bonnet_point.toml", [('spin = "fixed"', 'spin = "free"')])
    p = load_problem(path)
    assert "spin = 'free' cannot change the objective" in p.redundancy_warning()
    assert load_problem(PROBLEMS / "bonnet_point.toml").redundancy_warning() is None


@pytest.mark.parametrize("name", ["milling_pocket_corners.toml", "bonnet_raster.toml"])
def test_angle_of_recovers_the_angle_each_point_was_posed_with(name):
    """Round trip: pose every point at its own random redundant angle (IK), read the angles back."""
    p = load_problem(PROBLEMS / name)
    rng = np.random.default_rng(5)
    want = rng.uniform(-np.pi, np.pi, p.n_points)
    Q, kept = [], []
    for k in range(p.n_points):
        solutions = p.robot.ik(p.target_frames([k], [want[k]])[0, 0])
        if solutions:
            Q.append(solutions[0])
            kept.append(k)
    assert len(kept) >= p.n_points // 2
    Q = np.array(Q)
    # angle_of reads point k's frame at row k: pose rows for the points that have an IK solution
    full = np.tile(Q[:1], (p.n_points, 1))
    full[kept] = Q
    got = p.angle_of(full)[kept]
    np.testing.assert_allclose(np.angle(np.exp(1j * (got - want[kept]))), 0.0, atol=1e-9)
