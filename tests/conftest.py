import os
from pathlib import Path

import numpy as np
import pytest

import nlpplan

# no detached -O1 compiles after test processes (and the commands they start) end: they would
# share the test run's two cores; tests/test_tier_up.py turns it on where it is the subject
os.environ.setdefault("NLPPLAN_TIER_UP", "0")


@pytest.fixture(scope="session")
def kuka():
    return nlpplan.load_robot("kuka_kr600_r2830")


@pytest.fixture(scope="session")
def abb():
    return nlpplan.load_robot("abb_irb2600")


def mdh_fk_reference(mdh, q):
    """Independent numpy forward kinematics (Craig's modified DH), flange pose 4x4."""
    T = np.eye(4)
    for (a, alpha, d, offset), qi in zip(mdh, q):
        ca_, sa = np.cos(alpha), np.sin(alpha)
        th = qi + offset
        ct, st = np.cos(th), np.sin(th)
        link = np.array([[ct, -st, 0, a],
                         [st * ca_, ct * ca_, -sa, -sa * d],
                         [st * sa, ct * sa, ca_, ca_ * d],
                         [0, 0, 0, 1]])
        T = T @ link
    return T


def mdh_frames_reference(mdh, q):
    """Independent numpy MDH frames 1..6 in the base frame (list of 4x4)."""
    T = np.eye(4)
    frames = []
    for (a, alpha, d, offset), qi in zip(mdh, q):
        ca_, sa = np.cos(alpha), np.sin(alpha)
        ct, st = np.cos(qi + offset), np.sin(qi + offset)
        T = T @ np.array([[ct, -st, 0, a], [st * ca_, ct * ca_, -sa, -sa * d],
                          [st * sa, ct * sa, ca_, ca_ * d], [0, 0, 0, 1]])
        frames.append(T)
    return frames


def skew_reference(v):
    return np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def compliance_reference(robot, q, at="tcp"):
    """Independent numpy 6x6 compliance C = J K^-1 J^T (+ series element, SPEC §2) at TCP/flange."""
    frames = mdh_frames_reference(robot.mdh, q)
    T_flange = frames[-1]
    tool = robot.tool
    T_tcp = T_flange @ tool.T_flange_tcp if tool is not None else T_flange
    point = (T_tcp if at == "tcp" else T_flange)[:3, 3]
    J = np.column_stack([np.concatenate([np.cross(T[:3, 2], point - T[:3, 3]), T[:3, 2]]) for T in frames])
    C = J @ np.diag(1.0 / np.asarray(robot.joint_stiffness)) @ J.T
    if tool is not None and tool.series is not None:
        T_d = T_flange @ tool.series.T_flange_element
        G = np.block([[np.eye(3), -skew_reference(point - T_d[:3, 3])], [np.zeros((3, 3)), np.eye(3)]])
        R6 = np.kron(np.eye(2), T_d[:3, :3])
        k = np.asarray(tool.series.stiffness)
        Cd = np.diag(np.where(np.isinf(k), 0.0, 1.0 / k))
        C = C + G @ R6 @ Cd @ R6.T @ G.T
    return C


PROBLEMS = Path(__file__).resolve().parent.parent / "problems"


def problem_variant(tmp_path, name, edits, out="variant.toml"):
    """A shipped problem file with textual ``edits`` [(old, new), ...] applied (each must occur)."""
    text = (PROBLEMS / name).read_text()
    for old, new in edits:
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / out
    path.write_text(text)
    return path
