"""Indices against independent numpy formulas, limits and invariances (docs/maths.md §3, §5)."""

import casadi as ca
import numpy as np
import pytest

import nlpplan
from nlpplan import Tool, indices
from nlpplan.indices import singularity_index_expr

CROSS_MOUNTED = np.array([[-1, 0, 0, 0.412], [0, 1, 0, 0], [0, 0, -1, 0.160], [0, 0, 0, 1.0]])
COAXIAL = np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0.25], [0, 0, 0, 1.0]])


def _la_numpy(q, limits):
    lo, hi = limits[:, 0], limits[:, 1]
    return np.mean((hi - lo) ** 2 / 8 * (1 / (q - lo) ** 2 + 1 / (hi - q) ** 2))


def _lb_numpy(J, L=1.0):
    JN = np.diag([1 / L] * 3 + [1] * 3) @ J
    M = JN @ JN.T
    return 6 / np.sqrt(np.trace(M) * np.trace(np.linalg.inv(M)))


def test_joint_limit_index_is_one_at_mid_range(kuka, abb):
    for robot in (kuka, abb):
        assert indices.joint_limit_index(robot, robot.joint_limits.mean(axis=1)) == pytest.approx(1.0, abs=1e-14)


def test_joint_limit_index_matches_formula_and_grows_towards_limits(kuka):
    Q = kuka.random_configurations(20, seed=1, margin=0.01)
    np.testing.assert_allclose(indices.joint_limit_index(kuka, Q),
                               [_la_numpy(q, kuka.joint_limits) for q in Q], rtol=1e-12)
    q = kuka.joint_limits.mean(axis=1)
    values = []
    for t in (0.0, 0.5, 0.9, 0.99):
        qq = q.copy()
        qq[2] = q[2] + t * (kuka.joint_limits[2, 1] - q[2])
        values.append(indices.joint_limit_index(kuka, qq))
    assert all(a < b for a, b in zip(values, values[1:]))
    assert all(v >= 1 for v in values)


def test_singularity_index_matches_condition_number_form(kuka, abb):
    for robot in (kuka, abb):
        Q = robot.random_configurations(20, seed=2, margin=0.05)
        for L in (1.0, 0.5):
            got = indices.singularity_index(robot, Q, L=L)
            want = [_lb_numpy(robot.jacobian(q), L) for q in Q]
            np.testing.assert_allclose(got, want, rtol=1e-7)
            assert np.all((got > 0) & (got <= 1))


def test_singularity_index_is_one_for_isotropic_jacobian():
    rng = np.random.default_rng(0)
    Qm, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    for L, c in ((1.0, 1.0), (0.7, 3.0)):
        J = np.diag([L] * 3 + [1] * 3) @ (c * Qm)  # J_N = c Q: M = c^2 I
        value = float(ca.Function("lb", [], [singularity_index_expr(ca.DM(J), L)])()["o0"])
        assert value == pytest.approx(1.0, rel=1e-12)


def test_singularity_index_is_finite_and_near_zero_at_wrist_singularity(kuka, abb):
    for robot in (kuka, abb):
        q = np.radians([10, -60, 40, 25, 0.0, 30])
        value = indices.singularity_index(robot, q)
        assert np.isfinite(value) and 0 <= value < 1e-4
        near = q.copy()
        near[4] = 1e-3
        assert indices.singularity_index(robot, near) < indices.singularity_index(robot, q + [0, 0, 0, 0, 0.3, 0])


def test_normal_stiffness_variants_match_numpy(abb):
    robot = abb.with_tool(Tool.from_matrix(COAXIAL))
    rng = np.random.default_rng(3)
    for q in robot.random_configurations(10, seed=4, margin=0.1):
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        c = robot.compliance(q)[:3, :3]
        assert indices.normal_stiffness(robot, q, n) == pytest.approx(1 / (n @ c @ n), rel=1e-10)
        assert indices.normal_stiffness(robot, q, n, variant="inverse_displacement") == pytest.approx(
            1 / np.linalg.norm(c @ n), rel=1e-10)
        oeo = 1 / np.sqrt(n @ np.linalg.inv(c @ c.T) @ n)
        assert indices.directional_compliance(robot, q, n) == pytest.approx(oeo, rel=1e-8)
        assert indices.normal_stiffness(robot, q, n, variant="ellipsoid") == pytest.approx(1 / oeo, rel=1e-8)
    with pytest.raises(nlpplan.ModelError, match="variant"):
        indices.normal_stiffness(robot, q, n, variant="In")


def test_directional_compliance_is_between_singular_values(kuka):
    for q in kuka.random_configurations(10, seed=5, margin=0.1):
        s = np.linalg.svd(kuka.compliance(q)[:3, :3], compute_uv=False)
        for e in np.eye(3):
            value = indices.directional_compliance(kuka, q, e)
            assert s[-1] * (1 - 1e-9) <= value <= s[0] * (1 + 1e-9)


def test_csf_and_deflection(kuka):
    robot = kuka.with_tool(Tool.from_matrix(CROSS_MOUNTED, axis="x"))
    q = np.radians([60, -70, 80, 10, 50, 20])
    a, s = np.array([0, 0, 1.0]), np.array([1.0, 0, 0])
    F = np.array([35.375, -69.121, 18.421])
    c = robot.compliance(q)[:3, :3]
    oeo = lambda e: 1 / np.linalg.norm(np.linalg.solve(c, e))
    csf = indices.comprehensive_compliance(robot, q, a, s, F[2], -35.0)
    assert csf == pytest.approx(oeo(a) * F[2] + oeo(s) * 35.0, rel=1e-10)
    np.testing.assert_allclose(indices.deflection(robot, q, F), c @ F, rtol=1e-12)


def test_batch_equals_single(kuka):
    Q = kuka.random_configurations(7, seed=8)
    n = np.array([0.0, 0.6, 0.8])
    batch = indices.normal_stiffness(kuka, Q, n)
    assert batch.shape == (7,)
    np.testing.assert_allclose(batch, [indices.normal_stiffness(kuka, q, n) for q in Q], rtol=1e-14)
    D = indices.deflection(kuka, Q, [1.0, 2.0, 3.0])
    assert D.shape == (7, 3)


def test_coaxial_tool_rotation_changes_no_compliance_index(kuka):
    robot = kuka.with_tool(Tool.from_matrix(COAXIAL))
    q = np.radians([30, -60, 70, 20, 45, 10])
    q_turned = q + np.radians([0, 0, 0, 0, 0, 50])  # rotation about the coaxial tool axis: q6 only
    np.testing.assert_allclose(robot.fk(q_turned)[:3, 2], robot.fk(q)[:3, 2], atol=1e-12)
    n = np.array([0.2, -0.3, 0.93])
    n /= np.linalg.norm(n)
    for fn in (lambda qq: indices.normal_stiffness(robot, qq, n),
               lambda qq: indices.directional_compliance(robot, qq, n),
               lambda qq: indices.singularity_index(robot, qq)):
        assert fn(q_turned) == pytest.approx(fn(q), rel=1e-12)
    assert indices.joint_limit_index(robot, q_turned) != pytest.approx(indices.joint_limit_index(robot, q))


def test_redundancy_check_separates_coaxial_from_cross_mounted(kuka):
    coaxial = kuka.with_tool(Tool.from_matrix(COAXIAL))
    cross = kuka.with_tool(Tool.from_matrix(CROSS_MOUNTED, axis="x"))
    assert indices.redundancy_effect(coaxial) < 1e-10
    assert not indices.redundancy_is_effective(coaxial)
    assert indices.redundancy_effect(cross) > 1e-3
    assert indices.redundancy_is_effective(cross)


def test_indices_stay_finite_at_singularities_limits_and_extreme_stiffness(kuka):
    from nlpplan import Tool as _Tool
    from nlpplan.planning.problem import Constraints, Objective, Problem
    from nlpplan.tasks import linear_path, milling_task

    robot = kuka.with_tool(_Tool.from_matrix(CROSS_MOUNTED, axis="x"))
    pos = linear_path(np.array([0.2, 2.0, 1.1]), np.array([0.2, 2.1, 1.1]), n_points=2)
    task = milling_task(pos, np.array([0, 0, 1.0]), feed_speed=0.01, force_components=[69.1, 35.4, 18.4])
    comp = Problem(robot, task, Objective("csf"), Constraints()).compiled()
    lo, hi = robot.joint_limits[:, 0], robot.joint_limits[:, 1]
    mid = robot.joint_limits.mean(axis=1)
    cases = [mid.copy() for _ in range(4)]
    cases[0][4] = 0.0          # wrist singularity
    cases[1][:] = lo           # every joint at its lower limit
    cases[2][:] = hi           # ... and upper limit
    cases[3][[2, 4]] = [0.0, 0.0]
    Q = np.array(cases)
    (report,) = comp.evaluate("point_report", Q, np.repeat(comp.parameters[:1], len(Q), axis=0))
    assert np.all(np.isfinite(report)), report
    assert indices.singularity_index(robot, Q[0]) == pytest.approx(0.0, abs=1e-6)
    assert indices.joint_limit_index(robot, Q[1]) > 1e15
    stiff = robot.with_joint_stiffness([1e12, 1e3, 1e12, 1e3, 1e12, 1e3])
    q = robot.random_configurations(5, seed=3, margin=0.2)
    assert np.all(np.isfinite(indices.normal_stiffness(stiff, q, [0, 0, 1])))
    assert np.all(np.isfinite(indices.directional_compliance(stiff, q, [0, 1, 0])))


def _jacobian_in_frame(robot, q, k, at):
    pose = robot.functions.pose
    fn = ca.Function("Jk", [pose.q], [pose.jacobian_in_joint_frame(k, at)])
    return np.array(fn(q))


def test_jacobian_in_a_joint_frame_is_the_base_jacobian_rotated_into_it(kuka, abb):
    """``jacobian_in_joint_frame(k)`` = diag(R, R)^T J with R the base-frame rotation of frame k
    (of frame 0, the robot base, for k = 0): checked against the numeric frames and Jacobian."""
    milling = kuka.with_tool(Tool.from_matrix(CROSS_MOUNTED))
    for robot in (milling, abb):
        for q in robot.random_configurations(4, seed=8, margin=0.05):
            frames = robot.joint_frames(q)
            for at in ("tcp", "flange"):
                J = robot.jacobian(q, at=at)
                for k in range(7):
                    R = robot.base[:3, :3] if k == 0 else frames[k - 1][:3, :3]
                    want = np.vstack([R.T @ J[:3], R.T @ J[3:]])
                    np.testing.assert_allclose(_jacobian_in_frame(robot, q, k, at), want, atol=1e-12)


def test_singularity_index_is_the_same_in_every_joint_frame_and_free_of_q1(kuka, abb):
    """L_b is invariant under J -> diag(R, R) J; the expression nlpplan keeps has no q1 in it."""
    milling = kuka.with_tool(Tool.from_matrix(CROSS_MOUNTED))
    for robot in (milling, abb):
        pose = robot.functions.pose
        for L in (1.0, 0.4):
            kept = indices.singularity_index_of_pose(pose, L, "tcp")
            assert not ca.depends_on(kept, pose.q[0])
            per_frame = ca.Function("lb", [pose.q], [ca.vertcat(*[
                singularity_index_expr(pose.jacobian_in_joint_frame(k, "tcp"), L) for k in range(7)])])
            for q in robot.random_configurations(6, seed=9, margin=0.05):
                want = _lb_numpy(robot.jacobian(q), L)
                np.testing.assert_allclose(np.array(per_frame(q)).ravel(), want, rtol=1e-12)
                turned = q + np.array([0.7, 0, 0, 0, 0, 0])
                assert indices.singularity_index(robot, turned, L=L) == pytest.approx(want, rel=1e-12)
