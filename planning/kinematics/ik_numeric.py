"""Numeric IK with Pinocchio: damped Gauss-Newton on the SE(3) error, warm-started along a path.

Each pose is solved from the previous solution extrapolated linearly (q_k-1 + (q_k-1 - q_k-2)),
so along a densely sampled path one or two iterations per pose suffice and the solver stays on
the arm configuration it started in. Error: e = log6(T(q)^-1 T_target) in the TCP frame (mm,
rad). Step: dq = Js^T (Js Js^T + lambda^2 I)^-1 es with Js, es the Jacobian / error whose linear
rows are divided by the arm's reach (dimensionless); lambda^2 = 0 away from singularities and
rises smoothly to ``DAMPING_MAX`` as the manipulability falls below ``DAMPING_BELOW`` (Nakamura's
rule), scaled down in proportion to |es| once |es| < ``FAR`` so that the last iterations near
the target are undamped Newton steps (quadratic convergence even close to a singularity). Far from the target (|es| > ``FAR``) the step is halved, and no joint moves more than
``MAX_STEP_RAD`` per iteration (a trust region: cold starts otherwise oscillate).
"""

from __future__ import annotations

import logging

import numpy as np
import pinocchio as pin

from planning.kinematics.fk import ForwardKinematics

log = logging.getLogger(__name__)

SOLVE_TOL_MM = 1e-6
SOLVE_TOL_RAD = 1e-9
DAMPING_BELOW = 1e-3
DAMPING_MAX = 1e-4
FAR = 0.1
MAX_STEP_RAD = 0.5
RESTARTS = 12
RESTART_SPREAD_RAD = 1.0


class NumericIK:
    """Warm-started path-following IK for any 6-joint Pinocchio model."""

    def __init__(self, fk: ForwardKinematics) -> None:
        self._fk = fk
        self._scale = np.array([1.0 / fk.reach_mm] * 3 + [1.0] * 3)

    def _solve_one(self, target: pin.SE3, q: np.ndarray, max_iter: int) -> tuple[np.ndarray, bool, int]:
        """Iterate from q towards ``target``; returns (q, converged, iterations)."""
        model, data, fid = self._fk.pin_model, self._fk.pin_data, self._fk.tcp_frame_id
        for it in range(max_iter + 1):
            pin.framesForwardKinematics(model, data, q)
            current_to_target = data.oMf[fid].actInv(target)
            err = pin.log6(current_to_target).vector
            if np.linalg.norm(err[:3]) < SOLVE_TOL_MM and np.linalg.norm(err[3:]) < SOLVE_TOL_RAD:
                return q, True, it
            if it == max_iter:
                break
            jac = pin.Jlog6(current_to_target.inverse()) @ pin.computeFrameJacobian(model, data, q, fid, pin.LOCAL)
            js = jac * self._scale[:, None]
            es = err * self._scale
            w = abs(np.linalg.det(js))
            e_norm = np.linalg.norm(es)
            lam2 = DAMPING_MAX * (1.0 - w / DAMPING_BELOW) ** 2 * min(1.0, e_norm / FAR) if w < DAMPING_BELOW else 0.0
            dq = js.T @ np.linalg.solve(js @ js.T + lam2 * np.eye(6), es)
            step = 0.5 if e_norm > FAR else 1.0
            step = min(step, MAX_STEP_RAD / max(np.abs(dq).max(), 1e-300))
            q = pin.integrate(model, q, step * dq)
        return q, False, max_iter

    def _solve_first(self, target: pin.SE3, q_seed: np.ndarray, max_iter: int) -> tuple[np.ndarray, bool, int]:
        """Solve from the seed; if that fails, from ``RESTARTS`` deterministic perturbations of it
        (spread growing to ~1 rad) and keep the converged solution nearest the seed."""
        q, ok, iterations = self._solve_one(target, q_seed, max_iter)
        if ok:
            return q, ok, iterations
        rng = np.random.default_rng(0)
        found: list[np.ndarray] = []
        for r in range(RESTARTS):
            spread = RESTART_SPREAD_RAD * (r + 1) / RESTARTS
            q, ok, it = self._solve_one(target, q_seed + rng.normal(0.0, spread, 6), max_iter)
            iterations += it
            if ok:
                found.append(q)
        if not found:
            return q, False, iterations
        best = min(found, key=lambda sol: float(np.linalg.norm(np.angle(np.exp(1j * (sol - q_seed))))))
        return best, True, iterations

    def solve_path(
        self, poses: np.ndarray, q_seed: np.ndarray, max_iter_first: int = 100, max_iter: int = 30
    ) -> tuple[np.ndarray, np.ndarray]:
        """Follow ``poses`` (N, 4, 4) base->TCP mm from ``q_seed`` (6,) rad.

        Returns q (N, 6) rad and converged (N,) bool. A pose that does not converge keeps the
        best iterate and the path continues from it.
        """
        poses = np.asarray(poses, dtype=np.float64)
        n = poses.shape[0]
        q_out = np.empty((n, 6))
        converged = np.zeros(n, dtype=bool)
        q = np.array(q_seed, dtype=np.float64)
        prev = q
        iterations = 0
        for i in range(n):
            guess = q if i < 2 else q + (q - prev)
            prev = q
            solve = self._solve_first if i == 0 else self._solve_one
            q, converged[i], it = solve(pin.SE3(poses[i]), guess, max_iter_first if i == 0 else max_iter)
            iterations += it
            q_out[i] = q
        log.debug("numeric IK: %d poses, %d iterations, %d not converged", n, iterations, n - converged.sum())
        return q_out, converged
