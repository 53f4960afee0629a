"""FK, Jacobians and URDF models against independent references (plain numpy D-H, URDF text
written here, finite differences)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from planning.kinematics import Kinematics, available_robots, load_robot
from planning.kinematics.dh import chain_frames, chain_product, dh_to_urdf, link_transforms
from planning.kinematics.fk import ForwardKinematics

PRESETS = ["paper-arm", "jaka-zu3", "jaka-zu5", "jaka-zu7", "jaka-zu12"]
JAKA = [p for p in PRESETS if p.startswith("jaka")]


def reference_link(row: np.ndarray, q: float) -> np.ndarray:
    """One plain D-H link A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha), theta = q + offset (mm, rad)."""
    a, d, alpha, off = row

    def rz(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])

    def rx(t):
        c, s = math.cos(t), math.sin(t)
        return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])

    def tr(x, z):
        m = np.eye(4)
        m[0, 3], m[2, 3] = x, z
        return m

    return rz(q + off) @ tr(0, d) @ tr(a, 0) @ rx(alpha)


def reference_fk(dh: np.ndarray, q: np.ndarray, tool: np.ndarray) -> np.ndarray:
    """Plain per-link product of :func:`reference_link`, one matrix at a time."""
    t = np.eye(4)
    for row, qi in zip(dh, q):
        t = t @ reference_link(row, qi)
    return t @ tool


def test_presets_are_listed():
    assert set(PRESETS) <= set(available_robots())


@pytest.mark.parametrize("name", PRESETS)
def test_fk_matches_plain_dh_product(name):
    model = load_robot(name)
    kin = Kinematics(model)
    rng = np.random.default_rng(7)
    q = rng.uniform(model.limits.q_min, model.limits.q_max, (50, 6))
    got = kin.fk(q)
    want = np.array([reference_fk(model.dh, qi, model.tool_offset_mm) for qi in q])
    assert np.abs(got - want).max() < 1e-9
    assert np.allclose(kin.fk(q[0]), want[0], atol=1e-9, rtol=0)


@pytest.mark.parametrize("name", PRESETS)
def test_link_transforms_and_frames_match_plain_links(name):
    """The vectorised links (cos / sin combinations of per-arm constant matrices) and their
    cumulative frames against the plain per-link product."""
    dh = load_robot(name).dh
    q = np.random.default_rng(11).uniform(-4.0, 4.0, (30, 6))
    links, frames = link_transforms(dh, q), chain_frames(dh, q)
    for n, qn in enumerate(q):
        t = np.eye(4)
        for i, (row, qi) in enumerate(zip(dh, qn)):
            want = reference_link(row, qi)
            assert np.abs(links[n, i] - want).max() < 1e-12
            t = t @ want
            assert np.abs(frames[n, i + 1] - t).max() < 1e-9
    assert np.array_equal(frames[:, 0], np.broadcast_to(np.eye(4), (30, 4, 4)))
    assert np.array_equal(chain_product(links), frames[:, 6])


@pytest.mark.parametrize("name", PRESETS)
def test_pinocchio_model_matches_vectorised_dh(name):
    import pinocchio as pin

    fk = ForwardKinematics(load_robot(name))
    rng = np.random.default_rng(3)
    for q in rng.uniform(-3, 3, (20, 6)):
        pin.framesForwardKinematics(fk.pin_model, fk.pin_data, q)
        assert np.abs(fk.pin_data.oMf[fk.tcp_frame_id].homogeneous - fk.fk(q)).max() < 1e-9


def test_tool_offset_moves_tcp_along_flange_axes():
    model = load_robot("paper-arm")
    tool = np.eye(4)
    tool[:3, 3] = [5.0, -3.0, 120.0]
    from dataclasses import replace

    with_tool = Kinematics(replace(model, tool_offset_mm=tool))
    bare = Kinematics(model)
    q = model.home_q
    flange = bare.fk(q)
    assert np.allclose(with_tool.fk(q)[:3, 3], flange[:3, :3] @ tool[:3, 3] + flange[:3, 3], atol=1e-9)


@pytest.mark.parametrize("name", ["paper-arm", "jaka-zu7"])
def test_jacobian_matches_finite_differences(name):
    kin = Kinematics(load_robot(name))
    q = load_robot(name).home_q + 0.1
    j = kin.jacobian(q)
    h = 1e-6
    t0 = kin.fk(q)
    for i in range(6):
        dq = np.zeros(6)
        dq[i] = h
        t1 = kin.fk(q + dq)
        assert np.allclose(j[:3, i], (t1[:3, 3] - t0[:3, 3]) / h, atol=1e-3)
        w = (t1[:3, :3] @ t0[:3, :3].T - np.eye(3)) / h  # skew(omega)
        assert np.allclose(j[3:, i], [w[2, 1], w[0, 2], w[1, 0]], atol=1e-5)


def test_manipulability_vanishes_at_the_elbow_singularity():
    model = load_robot("jaka-zu7")
    kin = Kinematics(model)
    stretched = np.array([0.3, 0.5, 0.0, 0.2, 1.0, 0.0])  # q3 = 0: upper arm and forearm aligned
    bent = stretched + np.array([0, 0, -1.2, 0, 0, 0])
    w = kin.manipulability(np.stack([stretched, bent]))
    assert w[0] < 1e-12 < 1e-3 < w[1]
    assert kin.condition_number(stretched[None])[0] > 1e8


@pytest.mark.parametrize("name", JAKA)
def test_jaka_reaches_forward_at_zero(name):
    model = load_robot(name)
    t = Kinematics(model).fk(np.zeros(6))
    a2, a3 = model.dh[1, 0], model.dh[2, 0]
    assert t[0, 3] > 0.9 * (a2 + a3)


def independent_urdf(name: str, dh: np.ndarray) -> str:
    """URDF written from the D-H table with each joint origin as xyz + rpy(alpha about x, offset about z)."""
    joints = []
    prev_a = prev_d = prev_alpha = prev_off = 0.0
    for i, (a, d, alpha, off) in enumerate(dh.tolist()):
        # joint i+1 origin = Rz(prev_off) Tz(prev_d) Tx(prev_a) Rx(prev_alpha): translation
        # (prev_a cos prev_off, prev_a sin prev_off, prev_d); rpy = (prev_alpha, 0, prev_off).
        xyz = (prev_a * math.cos(prev_off) / 1000, prev_a * math.sin(prev_off) / 1000, prev_d / 1000)
        joints.append(
            f'<link name="l{i + 1}"/><joint name="j{i + 1}" type="revolute">'
            f'<parent link="l{i}"/><child link="l{i + 1}"/>'
            f'<origin xyz="{xyz[0]!r} {xyz[1]!r} {xyz[2]!r}" rpy="{prev_alpha!r} 0 {prev_off!r}"/>'
            f'<axis xyz="0 0 1"/><limit lower="-3.0" upper="3.0" velocity="{1.5 + i / 10}" effort="10"/></joint>'
        )
        prev_a, prev_d, prev_alpha, prev_off = a, d, alpha, off
    tip = (prev_a * math.cos(prev_off) / 1000, prev_a * math.sin(prev_off) / 1000, prev_d / 1000)
    joints.append(
        f'<link name="tool0"/><joint name="jt" type="fixed"><parent link="l6"/><child link="tool0"/>'
        f'<origin xyz="{tip[0]!r} {tip[1]!r} {tip[2]!r}" rpy="{prev_alpha!r} 0 {prev_off!r}"/></joint>'
    )
    return f'<robot name="{name}"><link name="l0"/>{"".join(joints)}</robot>'


def _write_urdf_robot(tmp_path, name, urdf_text, frame):
    (tmp_path / f"{name}.urdf").write_text(urdf_text)
    toml = tmp_path / f"{name}.toml"
    toml.write_text(
        f'name = "{name}-urdf"\n[kinematics]\nurdf = "{name}.urdf"\ntool_frame = "{frame}"\n'
        "home_deg = [0, 10, -20, 0, 30, 0]\n"
        "[limits]\nacceleration_rad_s2 = [12.0, 12, 12, 20, 20, 20]\njerk_rad_s3 = [120.0, 120, 120, 200, 200, 200]\n"
        "[tool]\noffset_mm = [0, 0, 25]\n"
        "[work_plane]\norigin_mm = [400, 0, 0]\nx_axis = [1, 0, 0]\nnormal = [0, 0, 1]\n"
    )
    return load_robot(str(toml))


@pytest.mark.parametrize("name", JAKA)
def test_urdf_model_matches_dh_model(tmp_path, name):
    dh_model = load_robot(name)
    urdf_model = _write_urdf_robot(tmp_path, name, independent_urdf(name, dh_model.dh), "tool0")
    assert urdf_model.dh is None and urdf_model.tool_frame == "tool0"
    np.testing.assert_allclose(urdf_model.limits.q_min, -3.0)
    np.testing.assert_allclose(urdf_model.limits.q_max, 3.0)
    np.testing.assert_allclose(urdf_model.limits.v_max, [1.5, 1.6, 1.7, 1.8, 1.9, 2.0])
    np.testing.assert_allclose(urdf_model.limits.a_max, [12, 12, 12, 20, 20, 20])
    tool = np.eye(4)
    tool[2, 3] = 25.0
    rng = np.random.default_rng(11)
    q = rng.uniform(-3, 3, (30, 6))
    want = np.array([reference_fk(dh_model.dh, qi, tool) for qi in q])
    assert np.abs(Kinematics(urdf_model).fk(q) - want).max() < 1e-9


def test_generated_urdf_matches_dh_model(tmp_path):
    model = load_robot("jaka-zu5")
    lim = model.limits
    urdf_model = _write_urdf_robot(tmp_path, "gen", dh_to_urdf(model.dh, "zu5", lim.q_min, lim.q_max, lim.v_max), "flange")
    np.testing.assert_allclose(urdf_model.limits.q_max, lim.q_max)
    np.testing.assert_allclose(urdf_model.limits.v_max, lim.v_max)
    q = np.random.default_rng(2).uniform(-3, 3, (20, 6))
    tool = np.eye(4)
    tool[2, 3] = 25.0
    want = np.array([reference_fk(model.dh, qi, tool) for qi in q])
    assert np.abs(Kinematics(urdf_model).fk(q) - want).max() < 1e-9


def test_urdf_arm_numeric_ik_round_trip(tmp_path):
    dh_model = load_robot("jaka-zu7")
    urdf_model = _write_urdf_robot(tmp_path, "zu7", independent_urdf("zu7", dh_model.dh), "tool0")
    kin = Kinematics(urdf_model)
    assert not kin.closed_form
    q0 = np.radians([10, 40, -80, -40, 80, 20])
    target = kin.fk(q0 + 0.05)
    res = kin.ik(target, q0)
    assert res.ok[0]
    assert np.abs(kin.fk(res.q[0]) - target).max() < 1e-6
