"""Inverse kinematics: closed form for spherical-wrist MDH robots, numeric fallback otherwise.

The closed form covers the industrial pattern both built-in robots share (docs/maths.md §1):
alpha = (0, -90, 0, -90, +90, -90) deg, a_0 = a_4 = a_5 = 0, d_2 = d_3 = d_5 = 0. It returns up to
eight branches (shoulder front/back x elbow up/down x wrist flip), vectorised over many targets,
and then every ±2π twin of joints whose range spans 360° or more. :func:`inverse_kinematics`
verifies every answer with the CasADi forward kinematics (the single source of truth); the
batched node generator of the planners (``ladder.ik_nodes``) does not, and relies on the final
numeric re-check of every solution instead (branch errors measured ≤ 2e-14). Both expand twins with
:func:`in_range_twins`; :func:`nearest_solutions` follows a motion continuously (the controller's
view, used by the motion check and every branch-tracking step of the planners).
"""

from __future__ import annotations

import numpy as np

from ..errors import ModelError
from .pose_error import pose_error, tcp_poses

TWO_PI = 2.0 * np.pi
_PATTERN_ALPHA = np.radians([0.0, -90.0, 0.0, -90.0, 90.0, -90.0])


class ClosedFormIKWarning(UserWarning):
    """A robot without the closed-form structure: the numeric IK is used (slower, may miss branches)."""


def closed_form_reason(robot) -> str:
    """Why ``robot`` has no closed-form IK, in geometric terms ("" when it has one)."""
    mdh = robot.mdh
    reasons = []
    for i, what in ((1, "axis 1 not perpendicular to axis 2"), (2, "axes 2 and 3 not parallel"),
                    (3, "axis 3 not perpendicular to axis 4"), (4, "axis 4 not perpendicular to axis 5"),
                    (5, "axis 5 not perpendicular to axis 6")):
        if abs(abs(mdh[i, 1]) - abs(_PATTERN_ALPHA[i])) > 1e-12:
            reasons.append(f"{what} (alpha_{i} = {np.degrees(mdh[i, 1]):.6g} deg)")
        elif abs(mdh[i, 1] - _PATTERN_ALPHA[i]) > 1e-12:
            reasons.append(f"alpha_{i} = {np.degrees(mdh[i, 1]):.6g} deg instead of "
                           f"{np.degrees(_PATTERN_ALPHA[i]):.6g} (flip the sign of x_{i})")
    if abs(mdh[0, 1]) > 1e-12 or abs(mdh[0, 0]) > 1e-12:
        reasons.append("frame 0 is not on axis 1 (a_0, alpha_0 must be 0)")
    if max(abs(mdh[4, 0]), abs(mdh[5, 0]), abs(mdh[4, 2])) > 1e-12:
        reasons.append(f"axes 4, 5, 6 do not meet in one point (a_4 = {mdh[4, 0] * 1e3:.6g} mm, "
                       f"a_5 = {mdh[5, 0] * 1e3:.6g} mm, d_5 = {mdh[4, 2] * 1e3:.6g} mm)")
    if max(abs(mdh[1, 2]), abs(mdh[2, 2])) > 1e-12:
        reasons.append(f"sideways offset between the arm and the wrist (d_2 = {mdh[1, 2] * 1e3:.6g} mm, "
                       f"d_3 = {mdh[2, 2] * 1e3:.6g} mm)")
    return "; ".join(reasons)


def has_closed_form(robot) -> bool:
    mdh = robot.mdh
    return bool(np.allclose(mdh[:, 1], _PATTERN_ALPHA, rtol=0.0, atol=1e-12)
                and abs(mdh[0, 0]) < 1e-12 and abs(mdh[4, 0]) < 1e-12 and abs(mdh[5, 0]) < 1e-12
                and abs(mdh[1, 2]) < 1e-12 and abs(mdh[2, 2]) < 1e-12 and abs(mdh[4, 2]) < 1e-12)


def _wrap(angle):
    """Wrap to (-pi, pi]: ``pi - mod(pi - angle, 2 pi)``, bit for bit, with the (slow) ``mod``
    only where ``pi - angle`` is outside [0, 2 pi) (inside, ``mod`` returns it unchanged)."""
    y = np.pi - np.asarray(angle, dtype=float)
    out = y < 0.0
    out |= y >= TWO_PI
    if out.any():
        y[out] = np.mod(y[out], TWO_PI)
    return np.subtract(np.pi, y, out=y)


def _rz(theta):
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def _times(stack, C):
    """``stack @ C`` for a stack (n, 3, 3) and one matrix C (3, 3), as one (3n, 3) @ (3, 3)
    product: the same numbers as the stacked product (both run BLAS's dgemm; checked bit for bit
    on the ladders in tests/test_ladder_build.py) at a tenth of the time."""
    return (stack.reshape(-1, 3) @ C).reshape(stack.shape)


def _rx_const(alpha):
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def flange_targets(robot, T_tcp: np.ndarray) -> np.ndarray:
    """MDH frame-6 poses in MDH frame 0 for base→TCP poses ``T_tcp`` (..., 4, 4).

    That is ``base⁻¹ · T_tcp · T_flange_tcp⁻¹ · flange⁻¹``: the robot's fixed base and flange
    transforms (identity for hand-typed MDH robots) are folded out, so the closed form solves the
    pure MDH chain.
    """
    T = np.asarray(T_tcp, dtype=float)
    if robot.tool is not None:
        T = T @ np.linalg.inv(robot.tool.T_flange_tcp)
    if not np.array_equal(robot.flange, np.eye(4)):
        T = T @ np.linalg.inv(robot.flange)
    if not np.array_equal(robot.base, np.eye(4)):
        T = np.linalg.inv(robot.base) @ T
    return T


def closed_form_branches(robot, T_flange: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The eight analytic branches for flange poses ``T_flange`` (N, 4, 4).

    Returns ``q`` (N, 8, 6) rad with joints wrapped to (-pi, pi], and ``ok`` (N, 8): the branch
    exists (the wrist centre is reachable). Joint limits are not applied here.
    """
    T = np.asarray(T_flange, dtype=float).reshape(-1, 4, 4)
    n = T.shape[0]
    a = robot.mdh[:, 0]
    d = robot.mdh[:, 2]
    off = robot.mdh[:, 3]
    a1, a2, a3 = a[1], a[2], a[3]
    d1, d4, d6 = d[0], d[3], d[5]
    wrist = T[:, :3, 3] - d6 * T[:, :3, 2]
    wx, wy, wz = wrist[:, 0], wrist[:, 1], wrist[:, 2]

    theta = np.zeros((n, 8, 6))
    ok = np.ones((n, 8), dtype=bool)
    rho = np.hypot(a3, d4)
    phi = np.arctan2(d4, a3)
    base_angle = np.arctan2(wy, wx)
    for shoulder in range(2):
        th1 = base_angle + shoulder * np.pi
        X = np.cos(th1) * wx + np.sin(th1) * wy - a1
        Z = d1 - wz
        K = (X ** 2 + Z ** 2 - a2 ** 2 - a3 ** 2 - d4 ** 2) / (2.0 * a2)
        ratio = K / rho
        reach = np.abs(ratio) <= 1.0 + 1e-12
        acos = np.arccos(np.clip(ratio, -1.0, 1.0))
        toward = np.arctan2(Z, X)
        R01 = _times(_rz(th1), _rx_const(robot.mdh[1, 1]))  # shared by both elbows
        for elbow in range(2):
            th3 = -phi + (acos if elbow == 0 else -acos)
            c3, s3 = np.cos(th3), np.sin(th3)
            vx = a2 + a3 * c3 - d4 * s3
            vy = a3 * s3 + d4 * c3
            th2 = toward - np.arctan2(vy, vx)
            # Rotation of frame 3 in the base frame.
            R03 = _times(R01 @ _rz(th2), _rx_const(robot.mdh[2, 1])) @ _rz(th3)
            M = np.swapaxes(_times(R03, _rx_const(robot.mdh[3, 1])), -1, -2) @ T[:, :3, :3]
            # M = Rz(th4) Ry(b) Rz(th6), b = -sigma * th5 with sigma = sign(sin alpha_4) = +1 here.
            cb = np.clip(M[:, 2, 2], -1.0, 1.0)
            # |sin b|: sqrt(1 − cb²) loses half the digits near b = 0 or π (rounding noise 1e-16
            # becomes 1e-8, which hid the singularity), so there it comes from the off-diagonal
            # entries. Elsewhere both agree to < 1e-13 and the sqrt form is kept, so answers (and
            # the tie-breaks between exactly-equal wrist flips) stay bit-for-bit as before.
            sb_sqrt = np.sqrt(np.maximum(0.0, 1.0 - cb ** 2))
            sb_abs = np.where(sb_sqrt > 1e-3, sb_sqrt, np.hypot(M[:, 0, 2], M[:, 1, 2]))
            singular = sb_abs < 1e-8  # balances both errors: ~1e-8 on either side
            # There only th4 ± th6 is defined: th4 = 0 and, with b = 0, M = Rz(th4 + th6); with
            # b = π, M = Rz(th4 − th6)·diag(−1, 1, −1), so th4 − th6 = atan2(−M10, −M00).
            upright = cb > 0.0
            th6_singular = np.where(upright, np.arctan2(M[:, 1, 0], M[:, 0, 0]),
                                    -np.arctan2(-M[:, 1, 0], -M[:, 0, 0]))
            for flip in range(2):
                sb = sb_abs if flip == 0 else -sb_abs
                b = np.where(singular, np.where(upright, 0.0, np.pi if flip == 0 else -np.pi),
                             np.arctan2(sb, cb))
                safe = np.where(singular, 1.0, sb)
                th4 = np.where(singular, 0.0, np.arctan2(M[:, 1, 2] / safe, M[:, 0, 2] / safe))
                th6 = np.where(singular, th6_singular,
                               np.arctan2(M[:, 2, 1] / safe, -M[:, 2, 0] / safe))
                th5 = -b
                k = shoulder * 4 + elbow * 2 + flip
                theta[:, k] = np.stack([th1, th2, th3, th4, th5, th6], axis=-1)
                ok[:, k] = reach
    q = _wrap(theta - off)
    return q, ok


def in_range_twins(rows: np.ndarray, limits: np.ndarray, eps: float = 1e-12) -> tuple[np.ndarray, np.ndarray]:
    """Every ``q + 2πk`` variant of the configurations ``rows`` (n, 6) within ``limits`` (6, 2).

    The one twin expansion of nlpplan (the closed-form IK and the planners' ladder nodes both use
    it). Joint by joint, so all offset products are never materialised. Values within ``eps`` of a
    limit are clipped onto it. Returns the expanded rows (r, 6) and, per row, the index of the
    configuration it came from (non-decreasing: the twins of one row stay together).
    """
    rows = np.asarray(rows, dtype=float).reshape(-1, 6)
    source = np.arange(rows.shape[0])
    for j in range(6):
        lo_j, hi_j = limits[j]
        base = rows[:, j]
        if base.size == 0:
            break
        kmin = int(np.floor((lo_j - base.max()) / TWO_PI)) - 1
        kmax = int(np.ceil((hi_j - base.min()) / TWO_PI)) + 1
        parts_q, parts_s = [], []
        for k in range(kmin, kmax + 1):
            value = base + TWO_PI * k
            inside = (value >= lo_j - eps) & (value <= hi_j + eps)
            if inside.any():
                block = rows.compress(inside, axis=0)
                block[:, j] = np.clip(value[inside], lo_j, hi_j)
                parts_q.append(block)
                parts_s.append(source[inside])
        if not parts_q:
            return np.zeros((0, 6)), np.zeros(0, dtype=int)
        rows = np.concatenate(parts_q) if len(parts_q) > 1 else parts_q[0]
        source = np.concatenate(parts_s) if len(parts_s) > 1 else parts_s[0]
    if source.size < 2 or np.all(source[1:] >= source[:-1]):
        return rows, source  # already grouped (no joint had twins)
    order = np.argsort(source, kind="stable")
    return rows.take(order, axis=0), source[order]


def expand_twins(q: np.ndarray, limits: np.ndarray) -> list[np.ndarray]:
    """All ``q + 2πk`` variants of one configuration (6,) that lie within ``limits`` (6, 2)."""
    rows, _ = in_range_twins(np.asarray(q, dtype=float)[None, :], limits)
    return list(rows)


def nearest_twin(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """``q + 2πk`` (per joint) nearest ``q_ref`` (broadcasting), joint limits not applied."""
    return q + TWO_PI * np.round((q_ref - q) / TWO_PI)


def nearest_solutions(robot, T_tcp: np.ndarray, q_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The IK solution of each target ``T_tcp`` (N, 4, 4) nearest ``q_ref`` (N, 6) in joint space.

    What a controller does when it follows a Cartesian motion: it continues from where it is.
    Closed form: every branch, moved to its ±2π twin nearest ``q_ref`` joint by joint, and the
    branch nearest in the Chebyshev metric (ties: lower branch number). Joint limits are *not*
    applied (a continuation that leaves them is for the caller to report). Robots without a
    closed form: Newton steps on the CasADi forward kinematics and Jacobian from ``q_ref``.

    Returns ``q`` (N, 6), ``branch`` (N,) the closed-form branch number (shoulder·4 + elbow·2 +
    wrist flip; −1 without a closed form) and ``ok`` (N,) whether a solution exists.
    """
    T_tcp = np.asarray(T_tcp, dtype=float).reshape(-1, 4, 4)
    q_ref = np.asarray(q_ref, dtype=float).reshape(-1, 6)
    n = T_tcp.shape[0]
    if not has_closed_form(robot):
        return _newton_track(robot, T_tcp, q_ref)
    branches, ok = closed_form_branches(robot, flange_targets(robot, T_tcp))
    return nearest_of_branches(branches, ok, q_ref)


def nearest_of_branches(branches: np.ndarray, ok: np.ndarray, q_ref: np.ndarray):
    """:func:`nearest_solutions`' choice among closed-form ``branches`` (N, 8, 6) that exist
    where ``ok`` (N, 8) (:func:`closed_form_branches` of the targets): ``(q, branch, ok)``."""
    q_ref = np.asarray(q_ref, dtype=float).reshape(-1, 6)
    moved = nearest_twin(branches, q_ref[:, None, :])
    dist = np.where(ok, np.max(np.abs(moved - q_ref[:, None, :]), axis=2), np.inf)
    best = np.argmin(dist, axis=1)
    rows = np.arange(q_ref.shape[0])
    return moved[rows, best], best.astype(int), np.isfinite(dist[rows, best])


def posture_branches(robot, Q: np.ndarray):
    """``(T, ik, branch)`` of configurations ``Q`` (N, 6): their TCP poses (N, 4, 4), the
    closed-form IK of those poses (``(branches (N, 8, 6), ok (N, 8))``, None without a closed
    form) and each configuration's branch number (:func:`branch_of`) — one forward and one
    inverse kinematics for callers that need all three (the motion check)."""
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    T = tcp_poses(robot, Q) if Q.shape[0] else np.zeros((0, 4, 4))
    if not has_closed_form(robot) or Q.shape[0] == 0:
        return T, None, np.full(Q.shape[0], -1, dtype=int)
    branches, ok = closed_form_branches(robot, flange_targets(robot, T))
    _, branch, found = nearest_of_branches(branches, ok, Q)
    return T, (branches, ok), np.where(found, branch, -1)


def branch_of(robot, Q: np.ndarray) -> np.ndarray:
    """(N,) closed-form branch number of each configuration ``Q`` (N, 6); −1 without a closed form."""
    Q = np.asarray(Q, dtype=float).reshape(-1, 6)
    if not has_closed_form(robot) or Q.shape[0] == 0:   # no poses needed
        return np.full(Q.shape[0], -1, dtype=int)
    return posture_branches(robot, Q)[2]


def _newton_track(robot, T_tcp, q_ref, iterations: int = 30, tol: float = 1e-10):
    """Gauss–Newton on the pose error (position, rotation vector) from ``q_ref``."""
    fk, jac = robot.functions.fk, robot.functions.jacobian_tcp
    out = np.array(q_ref, dtype=float)
    ok = np.zeros(len(out), dtype=bool)
    for i, (T, q) in enumerate(zip(T_tcp, out)):
        for _ in range(iterations):
            cur = np.array(fk(q))
            dp = T[:3, 3] - cur[:3, 3]
            R_err = T[:3, :3] @ cur[:3, :3].T
            w = 0.5 * np.array([R_err[2, 1] - R_err[1, 2], R_err[0, 2] - R_err[2, 0],
                                R_err[1, 0] - R_err[0, 1]])
            err = np.concatenate([dp, w])
            # the antisymmetric part w vanishes at a 180° orientation error too: require R_err ≈ I
            if np.max(np.abs(err)) < tol and np.trace(R_err) > 3.0 - 1e-9:
                ok[i] = True
                break
            J = np.array(jac(q))
            q = q + np.linalg.lstsq(J, err, rcond=None)[0]
        out[i] = q
    return out, np.full(len(out), -1, dtype=int), ok


def inverse_kinematics(robot, T_tcp, *, tol: float = 1e-9) -> list[np.ndarray]:
    """Every configuration within ``robot.joint_limits`` that reaches ``T_tcp`` (4x4, base→TCP).

    Sorted for determinism (by branch, then twin). The pose error of every answer is below
    ``max(tol, 1e-7)`` (m, and rotation-matrix entries).
    """
    T_tcp = np.asarray(T_tcp, dtype=float)
    if T_tcp.shape != (4, 4) or not np.all(np.isfinite(T_tcp)):
        raise ModelError(f"ik: expected a finite 4x4 pose, got shape {T_tcp.shape}")
    if not has_closed_form(robot):
        from .ik_numeric import numeric_ik

        return numeric_ik(robot, T_tcp)
    T_flange = flange_targets(robot, T_tcp)
    branches, ok = closed_form_branches(robot, T_flange[None])
    Q, _ = in_range_twins(branches[0][ok[0]], robot.joint_limits)
    if Q.shape[0] == 0:
        return []
    err = pose_error(robot, Q, T_tcp)
    good = Q[err <= max(tol, 1e-7)]
    return _unique_rows(good)


def _unique_rows(Q: np.ndarray, tol: float = 1e-9) -> list[np.ndarray]:
    out: list[np.ndarray] = []
    for q in Q:
        if not any(np.max(np.abs(q - other)) < tol for other in out):
            out.append(q)
    return out
