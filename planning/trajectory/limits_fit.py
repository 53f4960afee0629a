"""Slow a contour down where, and only as much as, its joint motion needs to fit the limits.

The speed-limit curve already caps the windows of the time law at corners; what it cannot
predict (the tangential and cross terms, the 8 ms sampling) is caught here. Each iteration
samples the contour, takes the finite-difference ratios |v|/v_max, |a|/a_max, |j|/j_max per
sample (the validator's definition; rest states padded at both ends; the tool's speed by FK
against the requested drawing speed counts as velocity, and the change of that speed per
period against the job's tangential acceleration as acceleration, where it sets one), finds the windows the offending samples (and their
difference stencils) fall in, with one neighbour on each side, and scales those windows' speed caps and tangential limits by
``limit_margin * min(1 / r_v, 1 / sqrt(r_a), 1 / cbrt(r_j))`` (at least by the margin), and,
for the ``topp`` law, their joint acceleration budget by ``limit_margin * min(1 / r_a, 1 / sqrt(r_j))``
(a jerk there comes mostly from a change of acceleration, linear in that budget; the square
root halves the step, so that the cut ends nearer the least one that fits), until
nothing exceeds. Each new law shifts the sampling phase along the whole contour, so on a long
contour every fit can reveal a few new samples a per cent over a limit elsewhere; from the
second half of ``max_fit_iterations`` on, the margin is therefore applied once more per
iteration (``limit_margin ** 2``, ``** 3``, ...), and for the ``topp`` law every window is
slowed by that margin as well, so that the fit converges within its budget. Only this contour changes; the caller reports its speed factor (nominal
rest-to-rest duration at the requested speed / actual duration).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from planning.errors import TrajectoryError
from planning.kinematics import JointLimits
from planning.trajectory.differences import STENCIL_PAD, limit_ratios, sample_ratios
from planning.trajectory.drawing import ContourDrawer, PreparedContour, SampledContour
from planning.trajectory.params import TrajectoryParams

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FittedContour:
    """Result of the fit.

    Attributes:
        sampled: the contour under the final scales.
        caps: (W,) final window caps, mm/s.
        speed_factor: nominal duration (requested speed, no caps) / actual duration, <= 1.
        usage: (3, 6) max |v|/v_max, |a|/a_max, |j|/j_max per joint.
    """

    sampled: SampledContour
    caps: np.ndarray
    speed_factor: float
    usage: np.ndarray


_SPEED_SLACK = 0.005
"""How far over the requested drawing speed a chord between samples may go before the fit slows
its windows: half the validator's ``tool_speed`` tolerance (:data:`planning.validation.TOOL_SPEED_TOL`);
the law's cubic interpolation overshoots its grid speeds by a hair, which is not worth a
slow-down."""


def _tool_ratios(ratio: np.ndarray, drawer: ContourDrawer, q: np.ndarray, params: TrajectoryParams) -> None:
    """Fold the tool's own motion into ``ratio`` (rows of the padded samples, as
    :func:`sample_ratios` gives them): its speed (chord per period, FK of the samples ``q`` with
    rest copies before and after: the drawing's own motion, not the move's) over the requested
    drawing speed into the velocity column (the validator's ``tool_speed``: the joint path's
    clamped ends and corners can make a chord faster than the law's arc-length speed), and the
    change of that speed per period over the job's tangential acceleration limit, where it sets
    one, into the acceleration column. (The job's tangential jerk shapes the law's starts and
    stops, :func:`.topp.rest_envelope`; along the contour the joint jerk limits bound it.)"""
    padded = np.vstack([np.repeat(q[:1], STENCIL_PAD, axis=0), q, np.repeat(q[-1:], STENCIL_PAD, axis=0)])
    tool = drawer.kin.fk(padded)[:, :3, 3]
    speed = np.linalg.norm(np.diff(tool, axis=0), axis=1) / params.period_s
    ratio[: len(speed), 0] = np.maximum(ratio[: len(speed), 0], speed / (params.draw_speed_mm_s * (1.0 + _SPEED_SLACK)))
    a_tan = params.tangential_limits()[0]
    if np.isfinite(a_tan):
        d = np.abs(np.diff(speed)) / params.period_s / a_tan
        ratio[: len(d), 1] = np.maximum(ratio[: len(d), 1], d)


def fit_contour(
    drawer: ContourDrawer, prepared: PreparedContour, limits: JointLimits, params: TrajectoryParams, label: str,
    lead_in: np.ndarray | None = None,
) -> FittedContour:
    """Caps under which the contour's samples fit the joint limits (see module docstring).

    ``lead_in``: (``STENCIL_PAD``, 6) the samples the arm is at just before the contour's first
    sample (rad; the end of the move that lowers onto it): the stencils across the contour's
    start are checked on them instead of on rest copies (the move was planned with rest after
    it, so this is where that junction is checked as it will be streamed).

    Raises:
        TrajectoryError: still over a limit after ``max_fit_iterations`` or with a window
            below ``min_speed_factor`` of the requested speed.
    """
    scale = np.ones(len(prepared.caps))
    accel_scale = np.ones(len(prepared.caps))
    floor = params.min_speed_factor
    edges = prepared.edges
    half = params.max_fit_iterations // 2
    for iteration in range(params.max_fit_iterations):
        sampled = drawer.sample(prepared, scale, accel_scale)
        # rest before and after: the stencils across the contour's ends (into the moves) count
        head = np.repeat(sampled.q[:1], STENCIL_PAD, axis=0) if lead_in is None else lead_in
        padded = np.vstack([head, sampled.q, np.repeat(sampled.q[-1:], STENCIL_PAD, axis=0)])
        ratio = sample_ratios(padded, params.period_s, limits.v_max, limits.a_max, limits.j_max)
        _tool_ratios(ratio, drawer, sampled.q, params)
        over_padded = np.flatnonzero(ratio.max(axis=1) > 1.0)
        over = np.clip(over_padded - STENCIL_PAD, 0, len(sampled.s) - 1)
        if over.size == 0:
            factor = drawer.nominal_duration(prepared) / sampled.duration_s
            if factor < 0.999:
                log.debug("%s drawn at %.0f %% of the requested speed to fit the joint limits", label, 100 * factor)
            usage = limit_ratios(sampled.q, params.period_s, limits.v_max, limits.a_max, limits.j_max)
            return FittedContour(sampled, sampled.caps, min(factor, 1.0), usage)
        r = ratio[over_padded]
        margin = params.limit_margin ** (1 + max(iteration - half, 0))
        r_v, r_a, r_j = (np.maximum(r[:, k], 1.0) for k in range(3))
        step = margin * np.minimum.reduce([1.0 / r_v, r_a ** -0.5, r_j ** (-1.0 / 3.0)])
        # the topp law's acceleration budget: its accelerations, and the jerk of a change of
        # acceleration over a smoothing window, scale linearly with it (the jerk's share is cut
        # by its square root: half the step, fewer windows slowed more than they need)
        a_step = step if prepared.grid is None else margin * np.minimum(1.0 / r_a, r_j ** -0.5)
        # every window touched by the offending sample's stencil (samples k .. k + 3), and one
        # neighbour each side: a speed change that ends at a window edge starts in the neighbour
        s_lo = sampled.s[over]
        s_hi = sampled.s[np.minimum(over + 3, len(sampled.s) - 1)]
        w_lo = np.clip(np.searchsorted(edges, s_lo, side="right") - 2, 0, len(scale) - 1)
        w_hi = np.clip(np.searchsorted(edges, s_hi, side="right"), 0, len(scale) - 1)
        cut, a_cut = np.ones(len(scale)), np.ones(len(scale))
        span = w_hi - w_lo + 1  # each offending sample's windows lo .. hi, all at once
        windows = np.repeat(w_lo, span) + (np.arange(span.sum()) - np.repeat(np.cumsum(span) - span, span))
        np.minimum.at(cut, windows, np.repeat(step, span))
        np.minimum.at(a_cut, windows, np.repeat(a_step, span))
        if prepared.grid is not None and iteration >= half:
            # the topp law's samples shift phase along the whole contour with every new law, so
            # a last few per cent can move from window to window: the whole contour slows too
            cut, a_cut = np.minimum(cut, margin), np.minimum(a_cut, margin)
        if np.all(np.minimum(scale, accel_scale)[np.minimum(cut, a_cut) < 1.0] <= floor):
            break
        scale = np.maximum(scale * cut, floor)
        accel_scale = np.maximum(accel_scale * a_cut, floor)
    raise TrajectoryError(
        f"{label} still exceeds the joint limits after slowing down (worst v, a, j usage "
        f"{np.round(ratio.max(axis=0), 2).tolist()}); draw slower, simplify the contour or move the work plane"
    )
