"""Forward kinematics, Jacobians and manipulability of a RobotModel, in mm and rad.

Pinocchio holds the model (built once from the D-H table or the URDF, in mm) with a ``tcp`` frame
= flange * tool offset. D-H arms are also evaluated by a vectorised numpy D-H product (same
numbers as Pinocchio to ~1e-12 mm, checked in the tests) so that whole paths cost no Python loop;
URDF arms are evaluated by Pinocchio sample by sample.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from planning.kinematics.dh import chain_frames, chain_product, dh_to_pinocchio, link_basis, link_transforms_from
from planning.kinematics.model import RobotModel
from planning.kinematics.urdf import urdf_chain_mm

TCP_FRAME = "tcp"


def _build(model: RobotModel) -> tuple[pin.Model, int]:
    """Pinocchio model (mm) of ``model`` and the id of its added TCP frame."""
    if model.dh is not None:
        pm, flange = dh_to_pinocchio(model.dh)
    else:
        pm, flange = urdf_chain_mm(model.urdf_path, model.tool_frame)
    f = pm.frames[flange]
    tcp = pm.addFrame(
        pin.Frame(TCP_FRAME, f.parentJoint, flange, f.placement * pin.SE3(model.tool_offset_mm), pin.FrameType.OP_FRAME)
    )
    return pm, tcp


class ForwardKinematics:
    """Base->TCP kinematics of one arm.

    Attributes:
        pin_model, pin_data: the Pinocchio model (mm) and its data (not thread-safe: one
            ForwardKinematics per thread).
        tcp_frame_id: id of the TCP frame in ``pin_model``.
        reach_mm: characteristic length L of the arm, mm: the sum of the distances between
            consecutive joint origins after joint 1, plus the flange->TCP distance. Used to make
            Jacobian position rows dimensionless (manipulability, damping).
    """

    def __init__(self, model: RobotModel) -> None:
        self._dh = model.dh
        self._tool = model.tool_offset_mm
        self._basis = None if model.dh is None else link_basis(model.dh)
        self.pin_model, self.tcp_frame_id = _build(model)
        self.pin_data = self.pin_model.createData()
        placements = [self.pin_model.jointPlacements[j].translation for j in range(2, self.pin_model.njoints)]
        placements.append(self.pin_model.frames[self.tcp_frame_id].placement.translation)
        self.reach_mm = float(sum(np.linalg.norm(t) for t in placements))

    def fk(self, q: np.ndarray) -> np.ndarray:
        """q (6,) or (N, 6) rad -> (4, 4) or (N, 4, 4) base->TCP transforms, mm."""
        q = np.asarray(q, dtype=np.float64)
        qs = np.atleast_2d(q)
        if self._dh is not None:
            out = chain_product(link_transforms_from(self._basis, self._dh[:, 3], qs)) @ self._tool
        else:
            out = np.empty((qs.shape[0], 4, 4))
            for i, qi in enumerate(qs):
                pin.framesForwardKinematics(self.pin_model, self.pin_data, qi)
                out[i] = self.pin_data.oMf[self.tcp_frame_id].homogeneous
        return out[0] if q.ndim == 1 else out

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric TCP Jacobian in the base frame: (6, 6) or (N, 6, 6).

        Rows 0-2: TCP linear velocity, mm/rad; rows 3-5: angular velocity, rad/rad (Pinocchio's
        LOCAL_WORLD_ALIGNED convention).
        """
        q = np.asarray(q, dtype=np.float64)
        qs = np.atleast_2d(q)
        if self._dh is not None:
            frames = chain_frames(self._dh, qs)
            z = frames[:, :6, :3, 2]
            o = frames[:, :6, :3, 3]
            p = (frames[:, 6] @ self._tool)[:, None, :3, 3]
            out = np.concatenate([np.cross(z, p - o), z], axis=2).transpose(0, 2, 1)
        else:
            out = np.empty((qs.shape[0], 6, 6))
            for i, qi in enumerate(qs):
                out[i] = pin.computeFrameJacobian(
                    self.pin_model, self.pin_data, qi, self.tcp_frame_id, pin.LOCAL_WORLD_ALIGNED
                )
        return out[0] if q.ndim == 1 else out

    def _scaled_jacobian(self, q: np.ndarray) -> np.ndarray:
        j = np.array(self.jacobian(np.atleast_2d(q)))
        j[:, :3] /= self.reach_mm
        return j

    def manipulability(self, q: np.ndarray) -> np.ndarray:
        """(N,) Yoshikawa measure sqrt(det(Js Js^T)) = |det Js| of the position-scaled Jacobian.

        Js is the Jacobian with its linear rows divided by ``reach_mm``, so the measure is
        dimensionless (0 at a singularity). Measured: JAKA presets 0.02-0.05 over their default
        work planes; the paper arm (long reach_mm from its 310 mm offset, 65 mm forearm) peaks
        near 0.01 over its whole joint space and stays >= 0.0048 over its default plane.
        """
        return np.abs(np.linalg.det(self._scaled_jacobian(q)))

    def condition_number(self, q: np.ndarray) -> np.ndarray:
        """(N,) 2-norm condition number of the position-scaled Jacobian (inf at a singularity)."""
        s = np.linalg.svd(self._scaled_jacobian(q), compute_uv=False)
        with np.errstate(divide="ignore"):
            return s[:, 0] / s[:, -1]
