"""Closed-form IK for D-H arms with a spherical wrist, vectorised over all poses.

Family handled (the paper's Table 1 arm, PUMA-like arms): alpha_1 = +-90 deg, alpha_2 = 0,
alpha_3 = +-90 deg, alpha_4 = +-90 deg, alpha_5 = +-90 deg and a_4 = a_5 = a_6 = d_5 = 0, so that
axes 4, 5 and 6 meet at the wrist centre (the origin of frames 4 and 5). d_2 + d_3 is a lateral
shoulder offset along the joint-2 axis; d_4 a forearm length along the joint-4 axis.

Every pose has up to 8 solutions, indexed by three bits: shoulder (0 "front": theta_1 turns
the a_1 offset towards the wrist centre, 1 "back": reaching over the base), elbow (0 "pos" /
1 "neg": the sign of sin(psi), psi = theta_3 + atan2(-d_4 sin(alpha_3), a_3) the elbow angle
of the planar two-link problem of joints 2-3) and wrist (0 "pos" / 1 "neg": the sign of
sin(theta_5)). The elbow sign is not "up/down" in the base frame in general (that depends on
the shoulder branch and on where the arm points), so the labels name the signs.
Within one branch the solution is continuous in the pose away from singularities, so following a
fixed branch over a path gives one arm configuration without flips.
"""

from __future__ import annotations

import numpy as np

from planning.kinematics.dh import chain_product, link_basis, link_transforms_from

N_BRANCHES = 8
_REACH_EPS = 1e-12


def _rx(alpha: float) -> np.ndarray:
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def is_spherical_wrist(dh: np.ndarray | None, tol: float = 1e-9) -> bool:
    """True if the (6, 4) D-H table (mm, rad) belongs to the family solved here."""
    if dh is None:
        return False
    a, d, alpha, _ = np.asarray(dh, dtype=np.float64).T
    right = np.pi / 2
    return bool(
        np.all(np.abs(np.abs(alpha[[0, 2, 3, 4]]) - right) < tol)
        and abs(alpha[1]) < tol
        and np.all(np.abs(a[3:]) < tol)
        and abs(d[4]) < tol
    )


def branch_label(branch: int) -> str:
    """Human-readable configuration of a branch index 0..7."""
    shoulder = "back" if branch & 4 else "front"
    elbow = "neg" if branch & 2 else "pos"
    wrist = "neg" if branch & 1 else "pos"
    return f"shoulder={shoulder} elbow={elbow} wrist={wrist}"


class SphericalWristIK:
    """All 8 closed-form solutions of a spherical-wrist arm for N TCP poses at once."""

    def __init__(self, dh: np.ndarray, tool_offset_mm: np.ndarray) -> None:
        """dh: (6, 4) [a_mm, d_mm, alpha_rad, theta_offset_rad]; tool_offset_mm: (4, 4) flange->TCP."""
        if not is_spherical_wrist(dh):
            raise ValueError("D-H table is not a spherical-wrist arm of the supported family")
        self._dh = np.asarray(dh, dtype=np.float64)
        self._tool_inv = np.linalg.inv(tool_offset_mm)
        a, d, alpha, offset = self._dh.T
        self._offset = offset
        self._basis3 = link_basis(self._dh[:3])  # links 1-3, for R03 of each branch
        self._s_alpha = np.sin(alpha)
        self._lateral = d[1] + d[2]
        self._forearm = float(np.hypot(a[2], d[3]))
        self._gamma = float(np.arctan2(-d[3] * self._s_alpha[2], a[2]))
        # Wrist axis z5 in the flange frame (A_6 = Rz Tz(d6) Rx(alpha6)), and the flange offset.
        self._z5_in_flange = _rx(alpha[5]).T[:, 2]
        self._rx6_t = _rx(alpha[5]).T

    def solve(self, poses: np.ndarray, branch: int | None = None) -> np.ndarray:
        """poses (N, 4, 4) base->TCP, mm -> q (N, 8, 6) rad (or (N, 1, 6) for one ``branch``
        index 0..7), NaN where a branch has no solution.

        Angles are wrapped to (-pi, pi] in theta and then shifted by -theta_offset; callers
        unwrap and shift by 2 pi as needed. Solving one branch costs about a quarter of all 8.
        """
        both = np.array([0, 1])
        shoulder, elbow, wrist = (both,) * 3 if branch is None else (
            np.array([(branch >> 2) & 1]), np.array([(branch >> 1) & 1]), np.array([branch & 1]))
        a, d, _, _ = self._dh.T
        sa = self._s_alpha
        flange = np.asarray(poses, dtype=np.float64) @ self._tool_inv
        rot = flange[:, :3, :3]
        w = flange[:, :3, 3] - d[5] * (rot @ self._z5_in_flange)
        n = w.shape[0]
        ns, ne, nw = len(shoulder), len(elbow), len(wrist)

        # Joint 1: r sin(theta1 - phi) = lateral * sin(alpha1), two roots (front / back).
        r = np.hypot(w[:, 0], w[:, 1])
        phi = np.arctan2(w[:, 1], w[:, 0])
        with np.errstate(divide="ignore", invalid="ignore"):
            s = self._lateral * sa[0] / r
        s = np.where(np.abs(s) <= 1 + _REACH_EPS, np.clip(s, -1, 1), np.nan)
        beta = np.arcsin(s)
        th1 = phi[:, None] + np.where(shoulder == 0, beta[:, None], np.pi - beta[:, None])  # (N, S)

        # Joints 2-3: planar two-link problem in frame 1.
        c1, s1 = np.cos(th1), np.sin(th1)
        x = c1 * w[:, 0, None] + s1 * w[:, 1, None] - a[0]
        y = np.broadcast_to(((w[:, 2] - d[0]) * sa[0])[:, None], x.shape)
        l2, l3 = a[1], self._forearm
        cpsi = (x**2 + y**2 - l2**2 - l3**2) / (2 * l2 * l3)
        cpsi = np.where(np.abs(cpsi) <= 1 + _REACH_EPS, np.clip(cpsi, -1, 1), np.nan)
        psi = np.arccos(cpsi)[:, :, None] * (1.0 - 2.0 * elbow)  # (N, S, E)
        th3 = psi - self._gamma
        th2 = np.arctan2(y, x)[:, :, None] - np.arctan2(l3 * np.sin(psi), l2 + l3 * np.cos(psi))

        q = np.empty((n, ns, ne, nw, 6))
        q[..., 0] = th1[:, :, None, None]
        q[..., 1] = th2[:, :, :, None]
        q[..., 2] = th3[:, :, :, None]
        q[..., :3] -= self._offset[:3]

        # Wrist: M = R03^T R06 Rx(alpha6)^T = Rz(t4) Rx(a4) Rz(t5) Rx(a5) Rz(t6).
        r03 = chain_product(link_transforms_from(self._basis3, self._offset[:3], q[:, :, :, 0, :3].reshape(-1, 3)))[:, :3, :3]
        r03 = r03.reshape(n, ns, ne, 3, 3)
        m = np.swapaxes(r03, -1, -2) @ (rot @ self._rx6_t)[:, None, None]
        s4a, s5a = sa[3], sa[4]
        c5 = np.clip(-m[..., 2, 2] * s4a * s5a, -1.0, 1.0)
        sign = 1.0 - 2.0 * wrist  # wrist bit 0: sin(theta5) >= 0
        th5 = np.arccos(c5)[..., None] * sign
        k = s5a * sign
        th4 = np.arctan2(m[..., 1, 2, None] * k, m[..., 0, 2, None] * k)
        k6 = s4a * sign
        th6 = np.arctan2(-m[..., 2, 1, None] * k6, m[..., 2, 0, None] * k6)
        q[..., 3] = th4 - self._offset[3]
        q[..., 4] = th5 - self._offset[4]
        q[..., 5] = th6 - self._offset[5]
        return q.reshape(n, ns * ne * nw, 6)
