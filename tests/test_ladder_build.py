"""Issue 20: the faster ladder build gives the same ladder, bit for bit.

The IK's angle wrap without ``mod`` inside the range, the per-chunk slices and counts instead of
per-point masks, and the IK of the next chunks in worker threads: each is checked against the
plain formula or a serial build written here.
"""

import math

import numpy as np

import nlpplan
from conftest import PROBLEMS
from nlpplan.model.ik import _wrap, in_range_twins
from nlpplan.planning.ladder import angle_grid, build_ladder, ik_nodes
from nlpplan.planning.tolerance import rows_within_bounds, within_bounds


def test_wrap_is_the_mod_formula_bit_for_bit():
    rng = np.random.default_rng(0)
    edges = [np.pi, -np.pi, 0.0, -0.0, 3 * np.pi, -3 * np.pi, 2 * np.pi, -2 * np.pi, 4 * np.pi,
             np.nextafter(np.pi, 0), np.nextafter(-np.pi, 0), np.nextafter(np.pi, 4), 1e-300, -1e-300]
    x = np.concatenate([rng.uniform(-20, 20, 100_000), rng.uniform(-np.pi, np.pi, 100_000), edges])
    plain = np.pi - np.mod(np.pi - x, 2 * np.pi)
    new = _wrap(x)
    assert np.array_equal(new, plain) and np.array_equal(np.signbit(new), np.signbit(plain))
    grid = rng.uniform(-7, 7, (50, 8, 6))
    assert np.array_equal(_wrap(grid), np.pi - np.mod(np.pi - grid, 2 * np.pi))


def test_twins_keep_their_source_order():
    limits = np.radians([[-185, 185], [-130, 20], [-100, 144], [-350, 350], [-120, 120], [-350, 350]])
    rng = np.random.default_rng(1)
    rows = rng.uniform(-np.pi, np.pi, (200, 6))
    out, source = in_range_twins(rows, limits)
    assert np.all(np.diff(source) >= 0)
    # every twin: its source row moved by whole turns, inside the limits; none missing
    turns = (out - rows[source]) / (2 * np.pi)
    assert np.allclose(turns, np.round(turns), atol=1e-12)
    assert np.all((out >= limits[:, 0] - 1e-12) & (out <= limits[:, 1] + 1e-12))
    expected = sum(np.prod([np.sum([(lo <= v + 2 * np.pi * k <= hi) for k in range(-3, 4)])
                            for v, (lo, hi) in zip(r, limits)]) for r in rows)
    assert out.shape[0] == expected


def test_threaded_build_equals_serial_and_the_counts_are_per_point():
    problem = nlpplan.load_problem(PROBLEMS / "milling_path_1000.toml")
    angles = angle_grid(math.radians(2.0))
    points = np.arange(0, 1000, 7)  # 143 points: several chunks of 55 points
    serial = build_ladder(problem, angles, points=points, threads=1, chunk_targets=10000)
    threaded = build_ladder(problem, angles, points=points, threads=2, chunk_targets=10000)
    for a, b in zip(serial.layers, threaded.layers):
        for field in ("q", "angle_index", "cost", "branch"):
            assert np.array_equal(getattr(a, field), getattr(b, field))
    assert serial.rejected == threaded.rejected and serial.n_evaluations == threaded.n_evaluations
    assert np.array_equal(serial.cells.cost, threaded.cells.cost, equal_nan=True)
    assert np.array_equal(serial.cells.reason, threaded.cells.reason)
    # the rejection counts, point by point, from the IK and the screen directly
    comp = problem.compiled()
    for local in (0, 54, 55, 142):
        k = points[local]
        T = problem.target_frames([k], angles).reshape(-1, 4, 4)
        q, target, reach, branch = ik_nodes(problem.robot, T, with_branch=True)
        f, h = comp.evaluate("point_screen", q, np.repeat(comp.parameters[k:k + 1], len(q), axis=0))
        ok = rows_within_bounds(h, comp.h_lower, comp.h_upper) & np.isfinite(f[:, 0])
        got = serial.rejected[local]
        assert got["nodes"] == len(q) and got["feasible_nodes"] == ok.sum() == serial.layers[local].size
        assert got["no_ik"] == np.sum(reach == 0)
        assert got["outside_joint_limits"] == np.sum((reach > 0) & ~np.isin(np.arange(angles.size), target))
        inside = within_bounds(h, comp.h_lower, comp.h_upper)
        for j, name in enumerate(comp.h_names):
            assert got[name] == np.sum(~inside[:, j])
        np.testing.assert_array_equal(serial.layers[local].q, q[ok])
        np.testing.assert_array_equal(serial.layers[local].cost, f[ok, 0])


def test_stack_times_one_matrix_is_the_stacked_product_bit_for_bit():
    from nlpplan.model.ik import _rx_const, _rz, _times

    rng = np.random.default_rng(2)
    for n in (1, 2, 7, 1000, 20000):
        stack = _rz(rng.uniform(-4, 4, n)) @ _rx_const(-np.pi / 2) @ _rz(rng.uniform(-4, 4, n))
        for C in (_rx_const(-np.pi / 2), _rx_const(np.pi / 2), _rx_const(0.0), rng.normal(size=(3, 3))):
            assert np.array_equal(_times(stack, C), stack @ C)
        wild = rng.normal(size=(n, 3, 3)) * rng.choice([1e-8, 1.0, 1e8], size=(n, 3, 3))
        assert np.array_equal(_times(wild, C), wild @ C)
