"""Symbolic kinematics and compliance in CasADi: the single source of truth.

Everything numeric in nlpplan (one configuration, batches, gradients inside IPOPT) evaluates the
expressions built here. Conventions (docs/maths.md §1–2):

* Modified DH (Craig): ``T_{i-1,i} = RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i + offset_i) TransZ(d_i)``;
  base → TCP = ``robot.base · T_01 ⋯ T_56 · robot.flange · T_flange_tcp`` (base and flange are the
  identity for hand-typed MDH robots; an imported URDF may need them).
* Geometric Jacobian rows ``[v; omega]`` in the base frame, at a chosen point ``p``:
  ``J_i = [z_i x (p - p_i); z_i]``. The same Jacobian with both rows expressed in joint frame k,
  ``diag(R_0k, R_0k)^T J``, is what quantities invariant under that rotation (``L_b``) are built
  from: it does not depend on q_1 and is far shorter (docs/maths.md §3).
* Robot compliance ``C_r = J K^-1 J^T``; a series element at frame {d} adds
  ``G R6 C_d R6^T G^T`` with ``G = [[I, -[r]x], [0, I]]``, ``r = p - p_d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

JOINT_COUNT = 6


def rot_x(angle) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_z(angle) -> ca.SX:
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(ca.horzcat(c, -s, 0), ca.horzcat(s, c, 0), ca.horzcat(0, 0, 1))


def _homogeneous(R, p) -> ca.SX:
    return ca.vertcat(ca.horzcat(R, p), ca.horzcat(0, 0, 0, 1))


def mdh_link(a, alpha, d, theta) -> ca.SX:
    """One MDH link transform ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)`` (4x4)."""
    ca_, sa = np.cos(alpha), np.sin(alpha)
    # Exact zeros for the +-90 deg twists keep the expressions small.
    ca_ = 0.0 if abs(ca_) < 1e-15 else ca_
    sa = 0.0 if abs(sa) < 1e-15 else sa
    Rx = ca.DM([[1, 0, 0], [0, ca_, -sa], [0, sa, ca_]])
    R = ca.mtimes(Rx, rot_z(theta))
    p = ca.vertcat(a, 0, 0) + ca.mtimes(R, ca.DM([0, 0, d]))
    return _homogeneous(R, p)


def joint_links(mdh: np.ndarray, q) -> list:
    """The six link transforms ``T_{i-1,i}`` (each 4x4 SX). ``mdh`` rows: a, alpha, d, offset (SI)."""
    links = []
    for i in range(JOINT_COUNT):
        a, alpha, d, offset = (float(v) for v in mdh[i])
        links.append(mdh_link(a, alpha, d, q[i] + offset))
    return links


def joint_frames(mdh: np.ndarray, q, base=None, links=None) -> list:
    """Base-frame poses of frames 1..6 (each 4x4 SX). ``mdh`` rows: a, alpha, d, offset (SI);
    ``base``: optional 4x4 robot base → MDH frame 0 (identity when None)."""
    frames = []
    T = ca.SX.eye(4) if base is None or np.array_equal(base, np.eye(4)) else ca.SX(ca.DM(base))
    for link in links if links is not None else joint_links(mdh, q):
        T = ca.mtimes(T, link)
        frames.append(T)
    return frames


def _inverse_homogeneous(T) -> ca.SX:
    R, p = T[0:3, 0:3], T[0:3, 3]
    return _homogeneous(R.T, -ca.mtimes(R.T, p))


def jacobian_in_joint_frame(links: list, end: ca.DM, k: int) -> ca.SX:
    """The geometric Jacobian (rows v; omega) of the point ``T_06 · end`` expressed in joint frame
    ``k`` (0 = MDH frame 0, before any base transform): ``diag(R_0k, R_0k)^T J``.

    Frames and point are built relative to frame k (inverse links below k, links above), so no
    base-frame product is formed and q_1 drops out: a rotation of the whole arm about axis 1 is
    a rotation of frame 0 seen from frame k. Classical result (Renaud 1981; Orin & Schrader 1984):
    an intermediate frame gives the shortest Jacobian of a 6R arm.
    """
    frames = []
    for i in range(1, JOINT_COUNT + 1):
        T = ca.SX.eye(4)
        if i >= k:
            for j in range(k, i):
                T = ca.mtimes(T, links[j])
        else:
            for j in range(k - 1, i - 1, -1):
                T = ca.mtimes(T, _inverse_homogeneous(links[j]))
        frames.append(T)
    point = ca.mtimes(frames[-1], end)[0:3, 3]
    return geometric_jacobian(frames, point)


def skew(v) -> ca.SX:
    return ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]),
                      ca.horzcat(-v[1], v[0], 0))


def geometric_jacobian(frames: list, point) -> ca.SX:
    """6x6 geometric Jacobian (rows v; omega, base frame) of the point ``point`` (3,)."""
    columns = []
    for T in frames:
        z = T[0:3, 2]
        p = T[0:3, 3]
        columns.append(ca.vertcat(ca.cross(z, point - p), z))
    return ca.horzcat(*columns)


def series_compliance(R_element, p_element, point, element_compliance: np.ndarray) -> ca.SX:
    """Compliance of a series element at frame {d}, mapped to ``point`` in the base frame (6x6).

    ``element_compliance`` is the diagonal (6,) in the element frame: 1/kx, 1/ky, 1/kz (m/N),
    1/krx, 1/kry, 1/krz (rad/(N m)); zero means rigid.
    """
    r = point - p_element
    G = ca.vertcat(ca.horzcat(ca.SX.eye(3), -skew(r)), ca.horzcat(ca.SX.zeros(3, 3), ca.SX.eye(3)))
    R6 = ca.diagcat(R_element, R_element)
    Cd = ca.diag(ca.DM(element_compliance))
    GR = ca.mtimes(G, R6)
    return ca.mtimes(ca.mtimes(GR, Cd), GR.T)


@dataclass(frozen=True)
class SymbolicPose:
    """Symbolic expressions of one configuration ``q`` (an SX 6-vector)."""

    q: ca.SX
    frames: list  # frames 1..6, base frame, 4x4 each
    links: list   # the link transforms T_{i-1,i}, 4x4 each
    flange_to_tcp: ca.DM  # T_6,flange · T_flange,tcp (the TCP in frame 6)
    flange_in_frame6: ca.DM  # T_6,flange
    T_flange: ca.SX
    T_tcp: ca.SX
    jacobian_tcp: ca.SX
    jacobian_flange: ca.SX
    compliance_tcp: ca.SX
    compliance_flange: ca.SX

    def jacobian(self, at: str = "tcp") -> ca.SX:
        return self.jacobian_tcp if at == "tcp" else self.jacobian_flange

    def compliance(self, at: str = "tcp") -> ca.SX:
        return self.compliance_tcp if at == "tcp" else self.compliance_flange

    def jacobian_in_joint_frame(self, k: int, at: str = "tcp") -> ca.SX:
        """:meth:`jacobian` with both rows expressed in joint frame ``k`` (0..6)."""
        end = self.flange_to_tcp if at == "tcp" else self.flange_in_frame6
        return jacobian_in_joint_frame(self.links, end, k)


def symbolic_pose(robot, q=None) -> SymbolicPose:
    """Build every kinematic and compliance expression of ``robot`` at the symbol ``q``."""
    if q is None:
        q = ca.SX.sym("q", JOINT_COUNT)
    links = joint_links(robot.mdh, q)
    frames = joint_frames(robot.mdh, q, robot.base, links=links)
    T_flange = frames[-1]
    if not np.array_equal(robot.flange, np.eye(4)):
        T_flange = ca.mtimes(T_flange, ca.DM(robot.flange))
    tool = robot.tool
    T_ft = ca.DM(tool.T_flange_tcp) if tool is not None else ca.DM.eye(4)
    T_tcp = ca.mtimes(T_flange, T_ft)
    p_tcp, p_flange = T_tcp[0:3, 3], T_flange[0:3, 3]
    J_tcp = geometric_jacobian(frames, p_tcp)
    J_flange = geometric_jacobian(frames, p_flange)
    flange = ca.DM(robot.flange)
    local = (links, ca.mtimes(flange, T_ft), flange)
    if robot.joint_stiffness is None:   # kinematics only (imported robot); compliance refuses
        return SymbolicPose(q, frames, *local, T_flange, T_tcp, J_tcp, J_flange, None, None)
    K_inv = ca.diag(ca.DM(1.0 / robot.joint_stiffness))
    C_tcp = ca.mtimes(ca.mtimes(J_tcp, K_inv), J_tcp.T)
    C_flange = ca.mtimes(ca.mtimes(J_flange, K_inv), J_flange.T)
    if tool is not None and tool.series is not None:
        T_element = ca.mtimes(T_flange, ca.DM(tool.series.T_flange_element))
        R_d, p_d = T_element[0:3, 0:3], T_element[0:3, 3]
        compliance_d = tool.series.compliance_diagonal
        C_tcp = C_tcp + series_compliance(R_d, p_d, p_tcp, compliance_d)
        C_flange = C_flange + series_compliance(R_d, p_d, p_flange, compliance_d)
    return SymbolicPose(q, frames, *local, T_flange, T_tcp, J_tcp, J_flange, C_tcp, C_flange)


class KinematicFunctions:
    """Named ``casadi.Function`` s of one robot, built once and shared by every evaluation.

    Inputs are ``q`` (6x1, rad); batches map a function over the columns of a 6xN matrix
    (``Function.map``) where they are evaluated.
    """

    def __init__(self, robot):
        pose = symbolic_pose(robot)
        self.pose = pose
        q = pose.q
        stacked_frames = ca.horzcat(*pose.frames)  # 4 x 24
        self.frames = ca.Function("frames", [q], [stacked_frames], ["q"], ["T_1to6"])
        self.fk = ca.Function("fk", [q], [pose.T_tcp], ["q"], ["T_tcp"])
        self.fk_flange = ca.Function("fk_flange", [q], [pose.T_flange], ["q"], ["T_flange"])
        self.jacobian_tcp = ca.Function("jacobian", [q], [pose.jacobian_tcp], ["q"], ["J"])
        self.jacobian_flange = ca.Function("jacobian_flange", [q], [pose.jacobian_flange], ["q"], ["J"])
        self.compliance_tcp = self.compliance_flange = None   # no joint stiffness: no compliance
        if pose.compliance_tcp is not None:
            self.compliance_tcp = ca.Function("compliance", [q], [pose.compliance_tcp], ["q"], ["C"])
            self.compliance_flange = ca.Function("compliance_flange", [q], [pose.compliance_flange],
                                                 ["q"], ["C"])
        # Position and axis of the TCP as flat vectors: what IK verification and batches need.
        self.tcp_pose_flat = ca.Function("tcp_pose_flat", [q], [ca.reshape(pose.T_tcp[0:3, :], 12, 1)],
                                         ["q"], ["Rp"])

    def jacobian(self, at: str) -> ca.Function:
        return self.jacobian_tcp if at == "tcp" else self.jacobian_flange

    def compliance(self, at: str) -> ca.Function:
        return self.compliance_tcp if at == "tcp" else self.compliance_flange
