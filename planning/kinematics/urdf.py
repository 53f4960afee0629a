"""URDF arms: a Pinocchio kinematic chain in millimetres, and the joint limits a URDF declares.

URDF files are in metres; every joint and frame placement is scaled by 1000 so that the model
(and so FK and Jacobians) is in millimetres like the rest of tracecell. Only the joints that
support ``tool_frame`` are kept (others, e.g. gripper fingers, are locked at 0); the kept chain
must be exactly 6 revolute joints.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from planning.errors import RobotModelError

M_TO_MM = 1000.0
N_JOINTS = 6


def _build(urdf: str | Path, tool_frame: str) -> tuple[pin.Model, int]:
    """Reduced Pinocchio model (still in metres) and the id of ``tool_frame`` in it."""
    path = Path(urdf)
    if not path.is_file():
        raise RobotModelError(f"URDF file {path} does not exist")
    try:
        full = pin.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as exc:
        raise RobotModelError(f"URDF file {path} cannot be parsed: {exc}") from None
    if not full.existFrame(tool_frame):
        raise RobotModelError(f"URDF file {path} has no frame {tool_frame!r}")
    parent = full.frames[full.getFrameId(tool_frame)].parentJoint
    chain = set(full.supports[parent]) - {0}
    locked = [j for j in range(1, full.njoints) if j not in chain]
    model = pin.buildReducedModel(full, locked, pin.neutral(full)) if locked else full
    kinds = {model.joints[j].shortname() for j in range(1, model.njoints)}
    if model.nq != N_JOINTS or model.nv != N_JOINTS or not kinds <= {"JointModelRZ", "JointModelRX", "JointModelRY", "JointModelRevoluteUnaligned"}:
        raise RobotModelError(
            f"URDF file {path}: the chain to {tool_frame!r} must be {N_JOINTS} revolute joints "
            f"with limits (got nq={model.nq}, joint types {sorted(kinds)})"
        )
    return model, model.getFrameId(tool_frame)


def urdf_joint_limits(urdf: str | Path, tool_frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position (rad) and velocity (rad/s) limits of the chain to ``tool_frame``.

    Returns (q_min, q_max, v_max), each (6,), in chain order (base to tip).
    """
    model, _ = _build(urdf, tool_frame)
    return (
        np.array(model.lowerPositionLimit),
        np.array(model.upperPositionLimit),
        np.array(model.velocityLimit),
    )


def urdf_chain_mm(urdf: str | Path, tool_frame: str) -> tuple[pin.Model, int]:
    """Pinocchio model of the chain to ``tool_frame`` with placements in mm, and the frame id."""
    model, frame_id = _build(urdf, tool_frame)
    for j in range(1, model.njoints):
        model.jointPlacements[j].translation = model.jointPlacements[j].translation * M_TO_MM
    for frame in model.frames:
        frame.placement.translation = frame.placement.translation * M_TO_MM
    return model, frame_id
