"""The IK front: one arm configuration for a whole path, continuous angles, every solution checked.

``Kinematics.ik_path`` solves all poses of a path in ONE configuration, the one nearest the seed:
closed form (vectorised, 8 branches) for spherical-wrist D-H arms (ik_spherical.py) and for
UR-type D-H arms such as the JAKA Zu (ik_ur.py), warm-started numeric IK otherwise. Joint
angles are continuous (each joint unwrapped to the previous sample, then the whole path shifted
by a multiple of 2 pi to lie nearest the seed inside the position limits). Every solution is
checked by FK: a pose is ``ok`` when its TCP position error <= ``POSITION_TOL_MM`` (1e-3 mm),
its orientation error (angle of R_fk^T R_target) <= ``ORIENTATION_TOL_RAD`` (1e-6 rad), all
joints are inside the position limits and, when ``max_step_rad`` is given, no joint moved more
than that since the previous sample (a configuration flip or a jump through a singularity).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from planning.errors import UnreachableError
from planning.kinematics.fk import ForwardKinematics
from planning.kinematics.ik_numeric import NumericIK
from planning.kinematics.ik_spherical import SphericalWristIK, branch_label, is_spherical_wrist
from planning.kinematics.ik_ur import URTypeIK, is_ur_type
from planning.kinematics.model import RobotModel

log = logging.getLogger(__name__)

POSITION_TOL_MM = 1e-3
ORIENTATION_TOL_RAD = 1e-6
DEFAULT_MAX_STEP_RAD = np.pi / 4
MIN_MANIPULABILITY = 1e-3
"""The least manipulability (:meth:`Kinematics.manipulability`, dimensionless; a comfortable pose
of these arms is a few 1e-2, 0 is singular) a plan may have at any sample: the validator's gate
(planning/validation.py) and the trajectory stage's own check (planning/trajectory/singularity.py),
which refuses the job instead."""
BRANCH_MATCH_RAD = 1e-6
"""How close (rad, every joint) one branch's solution at a joint state's own pose must be to that
state for the state to be in that branch (:meth:`Kinematics.configuration_of`)."""
TWO_PI = 2.0 * np.pi
_RANK_STRIDE = 32
"""Closed form: the branch is chosen on every this-many-th pose of a path, then solved alone."""

ClosedFormSolver = Callable[[np.ndarray, "int | None", np.ndarray], np.ndarray]
"""(poses (N, 4, 4) mm, branch index 0..7 or None for all 8, seed (6,) rad) -> (N, B, 6) rad."""


@dataclass(frozen=True)
class IKResult:
    """Joint solutions of a path.

    Attributes:
        q: (N, 6) joint angles, rad (continuous along the path).
        ok: (N,) bool: solved, FK-checked within the tolerances above, inside the position
            limits, and (if requested) no joint step above ``max_step_rad``.
        position_error_mm: (N,) |p_fk - p_target|, mm (inf where no solution exists).
        orientation_error_rad: (N,) rotation angle between FK and target orientation, rad.
        configuration: the arm configuration followed: for closed forms the branch's
            "shoulder=front|back elbow=pos|neg wrist=pos|neg" (the signs defined in
            ik_spherical.py / ik_ur.py for each family), "numeric from seed" for numeric IK.
    """

    q: np.ndarray
    ok: np.ndarray
    position_error_mm: np.ndarray
    orientation_error_rad: np.ndarray
    configuration: str

    def first_failure(self) -> int | None:
        """Index of the first pose that is not ``ok``, or None if all are."""
        bad = np.flatnonzero(~self.ok)
        return int(bad[0]) if bad.size else None

    @property
    def all_ok(self) -> bool:
        """True if every pose is ``ok``."""
        return bool(self.ok.all())


def _unwrap(q: np.ndarray) -> np.ndarray:
    """Unwrap (N, ..., 6) along axis 0, tolerating NaN rows (filled from the last finite row)."""
    finite = np.isfinite(q)
    if np.array_equal(finite.any(axis=0), finite.all(axis=0)):
        # every column all finite or all NaN (the common case): NaN needs no filling, and
        # where no step reaches pi, unwrapping changes nothing
        if not (np.abs(np.diff(q, axis=0)) >= np.pi).any():
            return q
        return np.unwrap(q, axis=0)
    idx = np.where(finite, np.arange(q.shape[0]).reshape((-1,) + (1,) * (q.ndim - 1)), 0)
    np.maximum.accumulate(idx, axis=0, out=idx)
    filled = np.take_along_axis(np.where(finite, q, 0.0), idx, axis=0)
    return np.where(finite, np.unwrap(filled, axis=0), np.nan)


def _shift_to_seed(q: np.ndarray, q_seed: np.ndarray, q_min: np.ndarray, q_max: np.ndarray) -> np.ndarray:
    """Shift each joint column of q (N, B, 6) by 2 pi k: the k putting its first finite value
    nearest the seed, unless a neighbouring k keeps the whole column inside the limits and that
    one does not."""
    finite = np.isfinite(q)
    all_finite = bool(finite.all())
    first = q[0] if all_finite else np.take_along_axis(q, np.argmax(finite, axis=0)[None], axis=0)[0]  # (B, 6)
    k0 = np.round((q_seed - first) / TWO_PI)
    if not all_finite:
        k0 = np.nan_to_num(k0)
    ks = np.stack([k0, k0 - 1, k0 + 1])  # (3, B, 6)
    cand = q[None] + TWO_PI * ks[:, None]  # (3, N, B, 6)
    inside = (cand >= q_min) & (cand <= q_max)
    if not all_finite:
        inside |= np.isnan(cand)
    inside = inside.all(axis=1)  # (3, B, 6)
    choice = np.where(inside[0], 0, np.where(inside[1], 1, np.where(inside[2], 2, 0)))
    k = np.take_along_axis(ks, choice[None], axis=0)[0]
    return q + TWO_PI * k


def _closed_form_solver(model: RobotModel) -> tuple[ClosedFormSolver | None, str]:
    """The closed-form solver of a D-H arm's family (None if it has none) and its name."""
    if is_spherical_wrist(model.dh):
        spherical = SphericalWristIK(model.dh, model.tool_offset_mm)
        return (lambda poses, branch, seed: spherical.solve(poses, branch)), "spherical-wrist closed-form"
    if is_ur_type(model.dh):
        return URTypeIK(model.dh, model.tool_offset_mm).solve, "UR-type closed-form"
    return None, "numeric"


class Kinematics:
    """FK, Jacobians and path IK of one arm (mm, rad). Not thread-safe (holds Pinocchio data)."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self._fk = ForwardKinematics(model)
        self._limits = model.limits
        self._closed, solver = _closed_form_solver(model)
        self._numeric = None if self._closed is not None else NumericIK(self._fk)
        log.debug("kinematics for %s: %s IK", model.name, solver)

    @property
    def closed_form(self) -> bool:
        """True if IK is solved in closed form (spherical-wrist or UR-type arm), False if numerically."""
        return self._closed is not None

    def fk(self, q: np.ndarray) -> np.ndarray:
        """q (6,) or (N, 6) rad -> (4, 4) or (N, 4, 4) base->TCP, mm."""
        return self._fk.fk(q)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """(6, 6) (or (N, 6, 6)) base-frame TCP Jacobian: linear rows mm/rad first, angular rad/rad."""
        return self._fk.jacobian(q)

    def manipulability(self, q: np.ndarray) -> np.ndarray:
        """(N,) Yoshikawa measure |det Js|, Js = Jacobian with linear rows / reach_mm (see fk.py)."""
        return self._fk.manipulability(q)

    def condition_number(self, q: np.ndarray) -> np.ndarray:
        """(N,) condition number of the position-scaled Jacobian."""
        return self._fk.condition_number(q)

    @property
    def reach_mm(self) -> float:
        """Characteristic length used to scale Jacobian position rows, mm."""
        return self._fk.reach_mm

    def configuration_of(self, q: np.ndarray) -> int | None:
        """The closed-form branch (0..7, see :func:`branch_label`) joint state ``q`` (6,) rad is in:
        the one whose solution at ``q``'s own pose is ``q`` (within :data:`BRANCH_MATCH_RAD`, up to
        whole turns); None for numeric IK, or where two branches meet there (a singular state)."""
        if self._closed is None:
            return None
        q = np.asarray(q, dtype=np.float64)
        solutions = self._shifted(self._closed(self.fk(q)[None], None, q), q)[0]  # (8, 6)
        off = np.abs(np.remainder(solutions - q + np.pi, TWO_PI) - np.pi).max(axis=1)
        matches = np.flatnonzero(np.nan_to_num(off, nan=np.inf) <= BRANCH_MATCH_RAD)
        return int(matches[0]) if matches.size == 1 else None

    def first_outside_configuration(self, poses: np.ndarray, branch: int, q_seed: np.ndarray) -> int | None:
        """Index of the first pose (N, 4, 4) mm that closed-form branch ``branch`` cannot solve
        inside the position limits (shifted by whole turns towards ``q_seed``, rad, as
        :meth:`ik_path` does; joint steps not checked), or None."""
        if self._closed is None:
            raise ValueError("configurations are closed-form branches; this arm's IK is numeric")
        poses = np.asarray(poses, dtype=np.float64)
        seed = np.asarray(q_seed, dtype=np.float64)
        q = self._shifted(self._closed(poses, branch, seed), seed)[:, 0]
        return self._check(poses, q, branch_label(branch), None).first_failure()

    def ik(self, pose: np.ndarray, q_seed: np.ndarray | None = None) -> IKResult:
        """Single pose (4, 4) mm: the solution in the configuration nearest ``q_seed`` (home if None)."""
        return self.ik_path(np.asarray(pose, dtype=np.float64)[None], q_seed)

    def ik_path(
        self, poses: np.ndarray, q_seed: np.ndarray | None = None, max_step_rad: float | None = DEFAULT_MAX_STEP_RAD
    ) -> IKResult:
        """Joint angles for a path of TCP poses in one configuration.

        Args:
            poses: (N, 4, 4) base->TCP transforms, mm.
            q_seed: (6,) rad; the configuration whose solution at poses[0] is nearest the seed
                (closed form: among the branches valid on the whole path if any) is followed.
                Defaults to the model's home.
            max_step_rad: largest joint change between consecutive samples counted as ``ok``;
                None disables the check (sparse poses).
        """
        poses = np.asarray(poses, dtype=np.float64)
        if poses.ndim != 3 or poses.shape[1:] != (4, 4):
            raise ValueError(f"poses must be (N, 4, 4), got {poses.shape}")
        seed = self.model.home_q if q_seed is None else np.asarray(q_seed, dtype=np.float64)
        if self._closed is not None:
            q, configuration = self._closed_form_path(poses, seed)
        else:
            q, converged = self._numeric.solve_path(poses, seed)
            q = np.where(converged[:, None], q, np.nan)
            q = _shift_to_seed(q[:, None], seed, self._limits.q_min, self._limits.q_max)[:, 0]
            configuration = "numeric from seed"
        return self._check(poses, q, configuration, max_step_rad)

    def _closed_form_path(self, poses: np.ndarray, seed: np.ndarray) -> tuple[np.ndarray, str]:
        """Follow the branch preferred on a subsample (every ``_RANK_STRIDE``-th pose and the
        last), solved alone on the whole path; if it is not valid everywhere, rank all 8 branches
        on the whole path instead. Both give the same choice when the preferred branch is valid
        everywhere (it is then also the best of the branches valid on the whole path)."""
        if len(poses) > 2 * _RANK_STRIDE:
            sub = np.r_[np.arange(0, len(poses) - 1, _RANK_STRIDE), len(poses) - 1]
            branch = int(self._rank_branches(self._shifted(self._closed(poses[sub], None, seed), seed), seed)[0])
            q = self._shifted(self._closed(poses, branch, seed), seed)[:, 0]
            if self._limits.contains(q).all():
                return q, branch_label(branch)
        q_all = self._shifted(self._closed(poses, None, seed), seed)
        branch = int(self._rank_branches(q_all, seed)[0])
        return q_all[:, branch], branch_label(branch)

    def _shifted(self, q: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Branch solutions (N, B, 6) unwrapped along the path and shifted by 2 pi k to the seed."""
        return _shift_to_seed(_unwrap(q), seed, self._limits.q_min, self._limits.q_max)

    def _rank_branches(self, q_all: np.ndarray, seed: np.ndarray) -> np.ndarray:
        """Branch indices best first, from shifted solutions ``q_all`` (N, B, 6): valid on every
        pose, then the most valid poses, then nearest the seed at the first pose."""
        valid = np.all(np.isfinite(q_all), axis=2) & self._limits.contains(q_all)  # (N, B)
        dist = np.linalg.norm(q_all[0] - seed, axis=1)
        dist = np.where(np.isfinite(dist), dist, np.inf)
        return np.lexsort((dist, -valid.sum(axis=0), ~valid.all(axis=0)))

    def _check(self, poses: np.ndarray, q: np.ndarray, configuration: str, max_step_rad: float | None) -> IKResult:
        finite = np.isfinite(q).all(axis=1)
        all_finite = bool(finite.all())
        t = self.fk(q if all_finite else np.where(finite[:, None], q, 0.0))
        d = t[:, :3, 3] - poses[:, :3, 3]
        pos_err = np.sqrt(np.add.reduce(d * d, axis=1))
        rel = np.swapaxes(t[:, :3, :3], 1, 2) @ poses[:, :3, :3]
        cos = np.minimum(np.maximum((rel[:, 0, 0] + rel[:, 1, 1] + rel[:, 2, 2] - 1.0) / 2.0, -1.0), 1.0)
        # arccos loses precision near 0: use the skew part for the small-angle magnitude.
        sx, sy, sz = rel[:, 2, 1] - rel[:, 1, 2], rel[:, 0, 2] - rel[:, 2, 0], rel[:, 1, 0] - rel[:, 0, 1]
        ori_err = np.arctan2(np.sqrt(sx * sx + sy * sy + sz * sz) / 2.0, cos)
        if not all_finite:
            pos_err = np.where(finite, pos_err, np.inf)
            ori_err = np.where(finite, ori_err, np.inf)
        ok = finite & (pos_err <= POSITION_TOL_MM) & (ori_err <= ORIENTATION_TOL_RAD) & self._limits.contains(q)
        if max_step_rad is not None and q.shape[0] > 1:
            steps = np.abs(np.diff(q, axis=0)).max(axis=1)
            ok[1:] &= ~(steps > max_step_rad)
        return IKResult(q, ok, pos_err, ori_err, configuration)

    def first_unreachable(self, poses: np.ndarray, q_seed: np.ndarray | None = None) -> int | None:
        """Index of the first pose (N, 4, 4) mm that the path IK cannot solve inside the position
        limits in the configuration chosen from ``q_seed`` (home if None), or None.

        Closed form costs microseconds per pose; numeric IK follows the poses warm-started.
        Joint steps are not checked, so sparse poses (corners, a coarse grid) are fine.
        """
        return self.ik_path(poses, q_seed, max_step_rad=None).first_failure()

    def require_reachable(self, poses: np.ndarray, q_seed: np.ndarray | None = None) -> None:
        """Raise UnreachableError naming the first unreachable pose (index, base mm), if any."""
        i = self.first_unreachable(poses, q_seed)
        if i is not None:
            raise UnreachableError(i, np.asarray(poses)[i, :3, 3], f"no IK solution inside the joint limits for {self.model.name}")
