"""Closed-form IK for UR-type D-H arms (JAKA Zu, Universal Robots), vectorised over all poses.

Family handled: alpha_1 = +-90 deg, alpha_2 = alpha_3 = 0, alpha_4 = +-90 deg, alpha_5 = +-90 deg,
alpha_6 = 0, a_1 = a_4 = a_5 = a_6 = 0 and a_2, a_3 != 0 (either sign). Axes 2, 3 and 4 are
parallel (along z_1 = z_2 = z_3); D = d_2 + d_3 + d_4 is the lateral offset along them. The wrist
is not spherical (d_5, d_6 offsets), so the wrist orientation enters the position problem.

Derivation (standard D-H, A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i + offset_i;
s_k = sin(alpha_k) = +-1 for k = 1, 4, 5). All vectors in the base frame, mm. Let R = [x6 y6 z6],
p be the flange pose (TCP pose times the inverse tool offset).

* Joint 1. The origin of frame 5 is p5 = p - d_6 z6. Frames 1..4 differ from frame 1 only by
  rotations about z_1 and translations a_2 x_2 + a_3 x_3 (perpendicular to z_1) + D z_1, and
  z_4 is perpendicular to z_1, so (p5 - o_1) . z_1 = D with z_1 = s_1 (sin t1, -cos t1, 0) and
  o_1 = (0, 0, d_1): r sin(t1 - phi) = D s_1, r, phi the polar coordinates of p5 in the base xy
  plane. Two roots: shoulder bit 0 t1 = phi + asin(D s_1 / r), bit 1 t1 = phi + pi - asin(..).
  r < |D| is out of reach; r = |D| is the shoulder singularity (both roots merge, p5 in the plane
  of axes 1 and 2).
* Joints 5, 6. z_1 = s_4 y_4 and R_46 = Rz(t5) Rx(alpha_5) Rz(t6), so z_1 in flange coordinates is
  s_4 (sin t5 cos t6, -sin t5 sin t6, -s_5 cos t5): cos t5 = -s_4 s_5 (z_1 . z6),
  |sin t5| = |(z_1 . x6, z_1 . y6)| (wrist bit 0: sin t5 >= 0, bit 1: <= 0, t5 by atan2, exact
  near 0), and t6 = atan2(-(z_1 . y6) k, (z_1 . x6) k), k = s_4 sign(sin t5).
  Wrist singularity: sin t5 = 0 (tool z parallel to axes 2-4); t6 is then free (only t2 + t3 + t4
  + -t6 matters): below ``WRIST_SINGULAR`` t6 is held at the value of the nearest regular pose of
  the path (earlier poses first), or at the seed's when the whole path is singular.
* Joints 2, 3. From R_46 (row 3 of R_46 is (s_5 sin t6, s_5 cos t6, 0)): z_4 = s_5 (sin t6 x6 +
  cos t6 y6), so o_4 = p5 - d_5 z_4 is known, and in frame 1 it is (a_2 c2 + a_3 c23,
  a_2 s2 + a_3 s23, D): the planar two-link problem X = c1 o4x + s1 o4y, Y = s_1 (o4z - d_1).
  Law of cosines cos t3 = (X^2 + Y^2 - a_2^2 - a_3^2) / (2 a_2 a_3), elbow bit 0: sin t3 >= 0, bit
  1: <= 0; t2 = atan2(Y, X) - atan2(a_3 sin t3, a_2 + a_3 cos t3). |cos t3| > 1 is out of reach.
* Joint 4. x_4 = R (row 1 of R_46)^T = cos t5 cos t6 x6 - cos t5 sin t6 y6 + sin t5 s_5 z6; in
  frame 1 it is (cos t234, sin t234, 0): t234 = atan2(s_1 x4z, c1 x4x + s1 x4y), t4 = t234 - t2 - t3.

Branches: index = 4 shoulder + 2 elbow + wrist, labels from ``ik_spherical.branch_label``
("shoulder=front|back elbow=pos|neg wrist=pos|neg"): the bits are the signs named above (the
elbow sign is that of sin t3, not "up/down" in the base frame, which depends on the shoulder
branch and the signs of a_2, a_3). Within one branch the solution is continuous in the pose away
from singularities, so following a fixed branch over a path gives one arm configuration.
"""

from __future__ import annotations

import numpy as np

WRIST_SINGULAR = 1e-10
"""|sin theta_5| below which theta_6 is free and held (see the module docstring). An arbitrary
held theta_6 changes the reproduced orientation by at most pi * this, rad."""
_REACH_EPS = 1e-12
_RIGHT = np.pi / 2
_BOTH = np.array([0, 1])
_BITS = (np.array([0]), np.array([1]))


def is_ur_type(dh: np.ndarray | None, tol: float = 1e-9) -> bool:
    """True if the (6, 4) D-H table (mm, rad) belongs to the family solved here."""
    if dh is None:
        return False
    a, _, alpha, _ = np.asarray(dh, dtype=np.float64).T
    return bool(
        np.all(np.abs(np.abs(alpha[[0, 3, 4]]) - _RIGHT) < tol)
        and np.all(np.abs(alpha[[1, 2, 5]]) < tol)
        and np.all(np.abs(a[[0, 3, 4, 5]]) < tol)
        and np.all(np.abs(a[1:3]) > tol)
    )


def _unit_or_nan(c: np.ndarray) -> np.ndarray:
    """A cosine/sine clipped to [-1, 1] if within rounding of it, NaN if out of reach."""
    return np.where(np.abs(c) <= 1 + _REACH_EPS, np.clip(c, -1.0, 1.0), np.nan)


def _wrap(x: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to (-pi, pi] (the angle of exp(i x): atan2 of its sine and cosine)."""
    return np.arctan2(np.sin(x), np.cos(x))


def _hold(values: np.ndarray, free: np.ndarray, default: float) -> np.ndarray:
    """Replace ``free`` entries of ``values`` (N, ...) by the nearest earlier determined entry
    along axis 0 (the first later one before any), or by ``default`` if the column has none.
    Determined = finite and not free; NaN entries that are not free stay NaN."""
    n = values.shape[0]
    known = np.isfinite(values) & ~free
    rows = np.arange(n).reshape((-1,) + (1,) * (values.ndim - 1))
    prev = np.maximum.accumulate(np.where(known, rows, -1), axis=0)
    nxt = np.flip(np.minimum.accumulate(np.flip(np.where(known, rows, n), axis=0), axis=0), axis=0)
    src = np.where(prev >= 0, prev, nxt)
    held = np.take_along_axis(values, np.minimum(src, n - 1), axis=0)
    return np.where(free, np.where(src < n, held, default), values)


class URTypeIK:
    """All 8 closed-form solutions of a UR-type arm for N TCP poses at once."""

    def __init__(self, dh: np.ndarray, tool_offset_mm: np.ndarray) -> None:
        """dh: (6, 4) [a_mm, d_mm, alpha_rad, theta_offset_rad]; tool_offset_mm: (4, 4) flange->TCP."""
        if not is_ur_type(dh):
            raise ValueError("D-H table is not a UR-type arm of the supported family")
        a, d, alpha, offset = np.asarray(dh, dtype=np.float64).T
        self._a2, self._a3 = float(a[1]), float(a[2])
        self._d1, self._d5, self._d6 = float(d[0]), float(d[4]), float(d[5])
        self._lateral = float(d[1] + d[2] + d[3])
        self._s1, self._s4, self._s5 = (float(np.sign(np.sin(alpha[k]))) for k in (0, 3, 4))
        self._offset = offset
        self._tool_inv = np.linalg.inv(tool_offset_mm)

    def solve(self, poses: np.ndarray, branch: int | None = None, q_seed: np.ndarray | None = None) -> np.ndarray:
        """poses (N, 4, 4) base->TCP, mm -> q (N, 8, 6) rad (or (N, 1, 6) for one ``branch``
        index 0..7), a branch's whole row NaN where it has no solution (out of reach).

        ``q_seed`` (6,) rad gives theta_6 on a path that is wrist-singular throughout (default
        q_6 = 0). Angles are wrapped to (-pi, pi] in theta and then shifted by -theta_offset;
        callers unwrap and shift by 2 pi as needed. Solving one branch costs about a quarter
        of all 8 (about 0.6 us per pose on jaka-zu7 for long paths; a short path costs mostly
        the fixed ~60 numpy calls).
        """
        if branch is None:
            shoulder, elbow, wrist = _BOTH, _BOTH, _BOTH
        else:
            shoulder, elbow, wrist = (_BITS[(branch >> k) & 1] for k in (2, 1, 0))
        flange = np.asarray(poses, dtype=np.float64) @ self._tool_inv
        n = flange.shape[0]
        rot = flange[:, :3, :3]  # columns x6, y6, z6 in the base frame
        p5 = flange[:, :3, 3] - self._d6 * rot[:, :, 2]

        # Joint 1 (N, S): r sin(t1 - phi) = D s_1.
        r = np.hypot(p5[:, 0], p5[:, 1])
        with np.errstate(divide="ignore", invalid="ignore"):
            beta = np.arcsin(_unit_or_nan(self._lateral * self._s1 / r))[:, None]
        th1 = np.arctan2(p5[:, 1], p5[:, 0])[:, None] + np.where(shoulder == 0, beta, np.pi - beta)
        c1, s1 = np.cos(th1), np.sin(th1)

        # Joints 5, 6 (N, S, W) from z_1 = s_1 (sin t1, -cos t1, 0) in flange coordinates
        # (u, v, w) = z_1 . (x6, y6, z6) = s_1 (sin t1 row 0 - cos t1 row 1) of R.
        uvw = (self._s1 * s1)[..., None] * rot[:, None, 0] - (self._s1 * c1)[..., None] * rot[:, None, 1]
        u, v, w = uvw[..., 0, None], uvw[..., 1, None], uvw[..., 2, None]  # (N, S, 1)
        sign = 1.0 - 2.0 * wrist
        sin5 = np.hypot(u, v)
        th5 = np.arctan2(sign * sin5, -self._s4 * self._s5 * w)
        k = self._s4 * sign
        th6 = np.arctan2(-v * k, u * k)
        free = sin5 < WRIST_SINGULAR
        if free.any():
            th6 = _hold(th6, free, 0.0 if q_seed is None else float(q_seed[5] + self._offset[5]))
        c5, s5, c6, s6 = np.cos(th5), np.sin(th5), np.cos(th6), np.sin(th6)

        # Joints 2, 3 (N, S, W, E): planar two-link problem for o_4 in frame 1.
        x6, y6, z6 = (rot[:, None, None, :, j] for j in range(3))  # (N, 1, 1, 3)
        o4 = p5[:, None, None] - self._d5 * (self._s5 * (s6[..., None] * x6 + c6[..., None] * y6))
        c1w, s1w = c1[..., None], s1[..., None]  # (N, S, 1)
        big_x = c1w * o4[..., 0] + s1w * o4[..., 1]
        big_y = self._s1 * (o4[..., 2] - self._d1)
        a2, a3 = self._a2, self._a3
        c3 = _unit_or_nan((big_x**2 + big_y**2 - a2**2 - a3**2) / (2.0 * a2 * a3))
        th3 = np.arccos(c3)[..., None] * (1.0 - 2.0 * elbow)
        th2 = np.arctan2(big_y, big_x)[..., None] - np.arctan2(a3 * np.sin(th3), a2 + a3 * np.cos(th3))

        # Joint 4 (N, S, W, E): t2 + t3 + t4 from x_4.
        x4 = (c5 * c6)[..., None] * x6 - (c5 * s6)[..., None] * y6 + (self._s5 * s5)[..., None] * z6
        th234 = np.arctan2(self._s1 * x4[..., 2], c1w * x4[..., 0] + s1w * x4[..., 1])
        th4 = _wrap(th234[..., None] - th2 - th3)

        ns, ne, nw = len(shoulder), len(elbow), len(wrist)
        q = np.empty((n, ns, ne, nw, 6))  # branch = 4 shoulder + 2 elbow + wrist
        q[..., 0] = th1[:, :, None, None]
        q[..., 1], q[..., 2], q[..., 3] = (np.swapaxes(t, 2, 3) for t in (th2, th3, th4))
        q[..., 4] = th5[:, :, None]
        q[..., 5] = th6[:, :, None]
        q -= self._offset
        q = q.reshape(n, ns * ne * nw, 6)
        q[np.isnan(q).any(axis=2)] = np.nan
        return q

