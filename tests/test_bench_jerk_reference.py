"""The jerk-limited reference of bench/jerk_reference.py on a path with a known answer: a straight
joint path q(s) = c s, where the fewest periods are those of a time-optimal jerk-limited
rest-to-rest profile along s (ruckig, computed here), and every solution it returns passes a
plain finite-difference check written here."""

from __future__ import annotations

import numpy as np
import ruckig

from bench.jerk_reference import REST_PAD, fewest_periods, padded
from planning.kinematics import JointLimits

DT = 0.008


def test_fewest_periods_on_a_straight_path_matches_the_jerk_limited_profile() -> None:
    length, speed = 6.0, 50.0
    c = np.array([0.004, -0.002, 0.003, 0.0, 0.001, 0.0])  # rad/mm
    limits = JointLimits(q_min=np.full(6, -10.0), q_max=np.full(6, 10.0), v_max=np.full(6, 3.0),
                         a_max=np.full(6, 12.0), j_max=np.full(6, 800.0))

    def path(s: np.ndarray) -> np.ndarray:
        return np.asarray(s)[:, None] * c

    # along s the binding joint gives a = a_max / max|c|, j = j_max / max|c|
    a_s, j_s = 12.0 / 0.004, 800.0 / 0.004
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [length]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [speed], [a_s], [j_s]
    out = ruckig.Trajectory(1)
    ruckig.Ruckig(1).calculate(inp, out)
    continuous_s = out.duration
    # a slow law to start from: twice the duration, smooth rest to rest
    slow = int(np.ceil(2 * continuous_s / DT))
    u = np.linspace(0.0, 1.0, slow + 1)
    law_s = length * (10 * u**3 - 15 * u**4 + 6 * u**5)

    n, inner, used = fewest_periods(law_s, length, path, limits, speed, DT, lower_s=0.5 * continuous_s)
    assert n < slow and len(inner) == n - 1 and used <= 1.0 + 1e-6
    s = np.r_[np.zeros(4), inner, np.full(4, length)]
    q = s[:, None] * c
    for order, lim in ((1, 3.0), (2, 12.0), (3, 800.0)):
        assert np.abs(np.diff(q, order, axis=0)).max() / DT**order <= lim * (1 + 1e-6)
    assert np.diff(s).min() >= 0.0 and np.diff(s).max() / DT <= speed * (1 + 1e-6)
    # the 8 ms differences average the jerk, so the samples may beat the continuous profile a
    # little, never by much; and the search must find nearly the whole gain
    assert 0.8 * continuous_s <= n * DT <= continuous_s + 3 * DT, (n * DT, continuous_s)
    assert REST_PAD == 3 and padded(np.array([1.0]), 2.0).tolist() == [0, 0, 0, 0, 1, 2, 2, 2, 2]
