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


def link_basis(dh: np.ndarray) -> np.ndarray:
    """(3, n, 4, 4) constant matrices B with A_i = cos(theta_i) B[0, i] + sin(theta_i) B[1, i] +
    B[2, i] for the n rows of a D-H table (every entry of A_i is linear in cos and sin of
    theta_i), mm. Build once per arm: :func:`link_transforms_from` then costs a few array ops."""
    a, d, alpha, _ = np.asarray(dh, dtype=np.float64).T
    ca, sa = np.cos(alpha), np.sin(alpha)
    basis = np.zeros((3, len(a), 4, 4))
    cos_part, sin_part, const = basis
    cos_part[:, 0, 0], cos_part[:, 1, 1], cos_part[:, 1, 2], cos_part[:, 0, 3] = 1.0, ca, -sa, a
    sin_part[:, 1, 0], sin_part[:, 0, 1], sin_part[:, 0, 2], sin_part[:, 1, 3] = 1.0, -ca, sa, a
    const[:, 2, 1], const[:, 2, 2], const[:, 2, 3], const[:, 3, 3] = sa, ca, d, 1.0
    return basis


def link_transforms_from(basis: np.ndarray, offset: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A_i for every sample from a :func:`link_basis` (3, n, 4, 4) and the table's theta
    offsets (n,) rad: q (N, n) rad -> (N, n, 4, 4), mm."""
    th = q + offset
    return np.cos(th)[..., None, None] * basis[0] + np.sin(th)[..., None, None] * basis[1] + basis[2]


def link_transforms(dh: np.ndarray, q: np.ndarray) -> np.ndarray:
    """A_i for every sample: q (N, 6) rad -> (N, 6, 4, 4), mm."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    return link_transforms_from(link_basis(dh), dh[:, 3], q)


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


def chain_product(links: np.ndarray) -> np.ndarray:
    """A_1 ... A_n of link transforms (N, n, 4, 4): (N, 4, 4), mm (the last of
    :func:`chain_frames`, without the intermediate frames)."""
    out = links[:, 0]
    for i in range(1, links.shape[1]):
        out = out @ links[:, i]
    return out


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
