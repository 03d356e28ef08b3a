"""Forward kinematics, Jacobian and compliance against independent truth."""

import numpy as np
import pytest

import nlpplan
from nlpplan import SeriesCompliance, Tool

from conftest import mdh_fk_reference


def test_kuka_hand_derived_pose(kuka):
    T = kuka.fk(np.radians([0, -90, 90, 0, 0, 0]))
    np.testing.assert_allclose(T[:3, 3], [1.815, 0.0, 2.290], atol=1e-12)


def test_abb_zero_pose_with_j2_offset(abb):
    T = abb.fk(np.zeros(6))
    np.testing.assert_allclose(T[:3, 3], [1.030, 0.0, 1.260], atol=1e-12)


@pytest.mark.parametrize("name", nlpplan.BUILTIN_ROBOTS)
def test_fk_matches_independent_mdh_implementation(name):
    robot = nlpplan.load_robot(name)
    for q in robot.random_configurations(50, seed=3):
        np.testing.assert_allclose(robot.fk(q), mdh_fk_reference(robot.mdh, q), atol=1e-12)


def test_tool_transform_applied(kuka):
    T_ft = np.eye(4)
    T_ft[:3, :3] = np.diag([-1.0, 1.0, -1.0])
    T_ft[:3, 3] = [0.412, 0.0, 0.160]
    robot = kuka.with_tool(Tool.from_matrix(T_ft, axis="x"))
    q = robot.random_configurations(1, seed=1)[0]
    np.testing.assert_allclose(robot.fk(q), kuka.fk(q) @ T_ft, atol=1e-12)
    np.testing.assert_allclose(robot.tool.axis, [1, 0, 0])


def _numeric_jacobian(robot, q, h=1e-7):
    J = np.zeros((6, 6))
    T0 = robot.fk(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        Tp, Tm = robot.fk(q + dq), robot.fk(q - dq)
        J[:3, i] = (Tp[:3, 3] - Tm[:3, 3]) / (2 * h)
        dR = (Tp[:3, :3] - Tm[:3, :3]) / (2 * h)
        W = dR @ T0[:3, :3].T
        J[3:, i] = [W[2, 1], W[0, 2], W[1, 0]]
    return J


@pytest.mark.parametrize("name", nlpplan.BUILTIN_ROBOTS)
def test_jacobian_matches_finite_differences(name):
    robot = nlpplan.load_robot(name).with_tool(
        Tool.from_translation_rpy([0.1, -0.05, 0.3], [0.2, -0.4, 0.7], axis="z"))
    for q in robot.random_configurations(10, seed=5):
        np.testing.assert_allclose(robot.jacobian(q), _numeric_jacobian(robot, q), atol=1e-6)


def test_flange_jacobian_is_flange_point(kuka):
    tool = Tool.from_translation_rpy([0.4, 0.0, 0.16], [0, 0, 0])
    robot = kuka.with_tool(tool)
    q = robot.random_configurations(1, seed=2)[0]
    np.testing.assert_allclose(robot.jacobian(q, at="flange"), kuka.jacobian(q), atol=1e-12)


@pytest.mark.parametrize("name", nlpplan.BUILTIN_ROBOTS)
def test_compliance_is_symmetric_psd_and_equals_j_kinv_jt(name):
    robot = nlpplan.load_robot(name)
    for q in robot.random_configurations(20, seed=7):
        C = robot.compliance(q)
        np.testing.assert_allclose(C, C.T, atol=1e-18)
        assert np.min(np.linalg.eigvalsh(C)) > -1e-15
        J = _numeric_jacobian(robot, q)
        np.testing.assert_allclose(C, J @ np.diag(1 / robot.joint_stiffness) @ J.T,
                                   rtol=1e-5, atol=1e-14)


def test_joint_frames_last_is_flange(abb):
    q = abb.random_configurations(1, seed=4)[0]
    frames = abb.joint_frames(q)
    assert frames.shape == (6, 4, 4)
    np.testing.assert_allclose(frames[-1], abb.fk_flange(q), atol=1e-12)


def _normal_stiffness_numpy(C, n):
    return 1.0 / (n @ C[:3, :3] @ n)


def test_axial_series_spring_adds_compliance_along_normal(abb):
    """Seed 000 Table 3's identity: 1/k_total = 1/k_robot + 1/k_d for a spring along n at the TCP."""
    k_d = 3e4 * 1e3  # 3e4 N/mm
    T_ft = np.eye(4)
    T_ft[:3, 3] = [0.0, 0.0, 0.25]
    T_fe = T_ft.copy()  # element frame at the TCP, z along the tool axis
    inf = float("inf")
    rigid_tool = Tool.from_matrix(T_ft, axis="z")
    soft_tool = Tool.from_matrix(T_ft, axis="z", series=SeriesCompliance((inf, inf, k_d, inf, inf, inf), T_fe))
    rigid, soft = abb.with_tool(rigid_tool), abb.with_tool(soft_tool)
    for q in abb.random_configurations(10, seed=11, margin=0.1):
        n = rigid.fk(q)[:3, 2]
        k_rigid = nlpplan.indices.normal_stiffness(rigid, q, n)
        k_soft = nlpplan.indices.normal_stiffness(soft, q, n)
        assert 1 / k_soft == pytest.approx(1 / k_rigid + 1 / k_d, rel=1e-10)
        np.testing.assert_allclose(k_rigid, _normal_stiffness_numpy(rigid.compliance(q), n), rtol=1e-12)


def test_torsional_element_about_joint6_equals_modified_k6(abb):
    k_m = 1.2e6 * 1e-3  # 1.2e6 N mm/rad
    inf = float("inf")
    T_ft = np.eye(4)
    T_ft[:3, 3] = [0.03, -0.02, 0.2]
    damper = SeriesCompliance((inf, inf, inf, inf, inf, k_m), np.eye(4))  # at the flange, about z6
    with_damper = abb.with_tool(Tool.from_matrix(T_ft, series=damper))
    k = np.array(abb.joint_stiffness)
    k[5] = 1 / (1 / k[5] + 1 / k_m)
    folded = abb.with_joint_stiffness(k).with_tool(Tool.from_matrix(T_ft))
    # seed 000: k6' = 1.16e6 N mm/rad from k6 = 3.48e7 in series with k_m = 1.2e6
    assert k[5] * 1e3 == pytest.approx(1.16e6, rel=2e-3)
    for q in abb.random_configurations(10, seed=12):
        np.testing.assert_allclose(with_damper.compliance(q), folded.compliance(q), rtol=1e-9, atol=1e-20)
