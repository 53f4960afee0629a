"""Small geometric helpers shared by the kinematics tests."""

from __future__ import annotations

import numpy as np


def rotz(t: np.ndarray) -> np.ndarray:
    """Homogeneous rotations about z by angles ``t`` (rad): shape ``t.shape + (4, 4)``."""
    c, s = np.cos(t), np.sin(t)
    r = np.zeros(t.shape + (4, 4))
    r[..., 0, 0], r[..., 0, 1], r[..., 1, 0], r[..., 1, 1] = c, -s, s, c
    r[..., 2, 2] = r[..., 3, 3] = 1.0
    return r
