"""Standard D-H tables: vectorised numpy link transforms, a Pinocchio model, and URDF text.

Convention (the paper's): A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i), theta_i = q_i +
theta_offset_i, base->flange T = A_1 ... A_6. A table is (6, 4) rows
[a_mm, d_mm, alpha_rad, theta_offset_rad]. Lengths stay in mm, except in URDF text (metres).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

FLANGE_FRAME = "flange"
MM_TO_M = 1e-3


def link_transforms(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A_i for every sample: q (N, 6) rad -> (N, 6, 4, 4), mm."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    a, d, alpha, offset = dh.T
    th = q + offset
    ct, st = np.cos(th), np.sin(th)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(q.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def chain_frames(dh: np.ndarray, q: np.ndarray, upto: int = 6) -> np.ndarray:
    """Cumulative frames T_0i = A_1 ... A_i for i = 0..upto: (N, upto+1, 4, 4), T_00 = I, mm.

    Only the first ``upto`` columns of q (N, >= upto) rad are used.
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    links = link_transforms(dh[:upto], q[:, :upto])
    frames = np.empty((links.shape[0], upto + 1, 4, 4))
    frames[:, 0] = np.eye(4)
    for i in range(upto):
        frames[:, i + 1] = frames[:, i] @ links[:, i]
    return frames


def _offset_link(row: np.ndarray) -> pin.SE3:
    """A_i at q_i = 0, as a Pinocchio SE3 (mm)."""
    return pin.SE3(link_transforms(row[None, :], np.zeros((1, 1)))[0, 0])


def dh_to_pinocchio(dh: np.ndarray) -> tuple[pin.Model, int]:
    """Pinocchio model of a D-H arm in mm and the id of its flange frame (after A_6).

    Revolute-Z joints: joint 1 at the base origin, joint i+1 placed at A_i(q_i = 0) of joint i's
    frame, so that joint i's frame is T_0,i-1 * Rz(q_i) and the flange is joint 6 * A_6(0).
    """
    model = pin.Model()
    model.name = "dh-arm"
    parent, placement = 0, pin.SE3.Identity()
    for i, row in enumerate(dh):
        parent = model.addJoint(parent, pin.JointModelRZ(), placement, f"joint{i + 1}")
        model.appendBodyToJoint(parent, pin.Inertia.Zero(), pin.SE3.Identity())
        placement = _offset_link(row)
    joint_frame = model.getFrameId("joint6")
    frame_id = model.addFrame(pin.Frame(FLANGE_FRAME, parent, joint_frame, placement, pin.FrameType.OP_FRAME))
    return model, frame_id


def _origin_xml(t: np.ndarray) -> str:
    xyz = " ".join(f"{v:.12g}" for v in t[:3, 3] * MM_TO_M)
    rpy = " ".join(f"{v:.17g}" for v in pin.rpy.matrixToRpy(t[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def dh_to_urdf(dh: np.ndarray, name: str, q_min: np.ndarray, q_max: np.ndarray, v_max: np.ndarray) -> str:
    """URDF text (metres) of a D-H arm: links base_link, link1..link6 and ``flange``.

    Joint i+1's origin is A_i(q_i = 0); the flange is a fixed joint at A_6(0) of link6. Limits in
    rad and rad/s. The URDF joint variables equal the D-H q (theta_i = q_i + theta_offset_i).
    """
    parts = [f'<?xml version="1.0"?>\n<robot name="{name}">', '  <link name="base_link"/>']
    parent, origin = "base_link", np.eye(4)
    for i, row in enumerate(dh):
        child = f"link{i + 1}"
        parts += [
            f'  <link name="{child}"/>',
            f'  <joint name="joint{i + 1}" type="revolute">',
            f'    <parent link="{parent}"/><child link="{child}"/>',
            f"    {_origin_xml(origin)}",
            '    <axis xyz="0 0 1"/>',
            f'    <limit lower="{q_min[i]:.17g}" upper="{q_max[i]:.17g}" velocity="{v_max[i]:.17g}" effort="100"/>',
            "  </joint>",
        ]
        parent, origin = child, _offset_link(row).homogeneous
    parts += [
        f'  <link name="{FLANGE_FRAME}"/>',
        '  <joint name="flange_joint" type="fixed">',
        f'    <parent link="{parent}"/><child link="{FLANGE_FRAME}"/>',
        f"    {_origin_xml(origin)}",
        "  </joint>",
        "</robot>",
        "",
    ]
    return "\n".join(parts)
