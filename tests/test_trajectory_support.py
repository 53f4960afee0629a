"""A stand-in arm for the trajectory tests: a Cartesian gantry dressed as a 6-joint robot.

q1..q3 are the tool position in decimetres (so "rad" limits of a few units are sensible),
q4..q6 are unused (always 0). The tool always points down (tool z = -base z), whatever q.
It has the surface of :class:`planning.kinematics.Kinematics` the trajectory stage uses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planning.kinematics import IKResult, JointLimits
from planning.workplane import WorkPlane

SCALE_MM = 100.0
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])


@dataclass
class GantryModel:
    limits: JointLimits
    home_q: np.ndarray
    name: str = "gantry"


class GantryKinematics:
    """q[:3] = position / 100 mm; FK/IK exact; manipulability 1 except where z < ``singular_below_mm``.

    ``sag`` bends the gantry: z = 100 q3 + sag * x^2 (mm), so a straight joint-space line between
    two points at the same height dips in the middle (by sag * (dx / 2)^2).
    """

    def __init__(self, v=2.0, a=20.0, j=400.0, q_span=10.0, singular_below_mm=-1e9, sag=0.0) -> None:
        six = np.ones(6)
        self.model = GantryModel(
            JointLimits(-q_span * six, q_span * six, v * six, a * six, j * six), np.array([0.0, 0.0, 1.0, 0, 0, 0])
        )
        self.singular_below_mm = singular_below_mm
        self.sag = sag

    def fk(self, q: np.ndarray) -> np.ndarray:
        q = np.atleast_2d(q)
        out = np.tile(np.eye(4), (len(q), 1, 1))
        out[:, :3, :3] = TOOL_DOWN
        out[:, :3, 3] = q[:, :3] * SCALE_MM
        out[:, 2, 3] += self.sag * out[:, 0, 3] ** 2
        return out

    def ik_path(self, poses: np.ndarray, q_seed=None, max_step_rad=None) -> IKResult:
        q = np.zeros((len(poses), 6))
        q[:, :3] = poses[:, :3, 3] / SCALE_MM
        q[:, 2] -= self.sag * poses[:, 0, 3] ** 2 / SCALE_MM
        ok = np.all(np.abs(q) <= self.model.limits.q_max, axis=1)
        return IKResult(q, ok, np.zeros(len(q)), np.zeros(len(q)), "gantry")

    def ik(self, pose: np.ndarray, q_seed=None) -> IKResult:
        return self.ik_path(np.asarray(pose)[None], q_seed)

    def manipulability(self, q: np.ndarray) -> np.ndarray:
        z = np.atleast_2d(q)[:, 2] * SCALE_MM
        return np.where(z < self.singular_below_mm, 0.0, 1.0)

    def configuration_of(self, q: np.ndarray) -> None:
        return None  # one configuration


def flat_plane(z_mm: float = 0.0) -> WorkPlane:
    """The base x-y plane shifted to height ``z_mm``, normal +z."""
    return WorkPlane.from_axes([0.0, 0.0, z_mm], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])


@dataclass
class SimpleTour:
    order: np.ndarray
    entries: np.ndarray
    reversed: np.ndarray


def in_order(n: int) -> SimpleTour:
    """Contours 0..n-1, each entered at its point 0."""
    return SimpleTour(np.arange(n), np.zeros(n, dtype=int), np.zeros(n, dtype=bool))


def test_gantry_round_trip() -> None:
    kin = GantryKinematics(sag=0.01)
    q = np.array([[0.1, -0.2, 0.3, 0, 0, 0]])
    res = kin.ik_path(kin.fk(q))
    assert res.all_ok and np.allclose(res.q, q)
    assert np.allclose(kin.fk(q)[0, :3, 2], [0, 0, -1])
