"""Rollator URDF and parameters: one source of truth, closed-form passive dynamics (SPEC 11)."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import pybullet as p
import pytest

from walker.core.config import GridConfig, WrenchConfig
from walker.errors import ConfigError
from walker.sim import rollator_urdf
from walker.sim.rollator_params import RollatorParams, link_inertias, passive_dynamics
from walker.sim.rollator_urdf import JOINT_NAMES, shipped_urdf_path, urdf_file, urdf_text


def test_shipped_urdf_equals_generated():
    assert shipped_urdf_path().read_text(encoding="utf-8") == urdf_text(RollatorParams())


def test_generator_main_writes_the_same_text(tmp_path):
    out = tmp_path / "rollator.urdf"
    assert rollator_urdf.main([str(out)]) == 0
    assert out.read_text(encoding="utf-8") == urdf_text()


def test_urdf_follows_the_parameters():
    params = RollatorParams(track_m=0.6, handle_mass_kg=0.5)
    root = ET.fromstring(urdf_text(params))
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert set(JOINT_NAMES.values()) <= set(joints)
    left = joints["left_wheel_joint"].find("origin").get("xyz").split()
    assert float(left[1]) == pytest.approx(0.3)
    assert joints["left_handle_joint"].get("type") == "fixed"
    assert joints["left_caster_swivel_joint"].find("axis").get("xyz") == "0 0 1"
    masses = {link.get("name"): float(link.find("inertial/mass").get("value"))
              for link in root.iter("link")}
    assert masses["left_handle"] == 0.5
    assert urdf_text(params) != urdf_text()


def test_mount_matches_controller_defaults():
    params, grid = RollatorParams(), GridConfig()
    assert (params.lidar_x_m, params.lidar_y_m, params.lidar_yaw_rad) == (
        grid.lidar_x_m, grid.lidar_y_m, grid.lidar_yaw_rad)
    assert params.handle_offset_m == WrenchConfig().handle_offset_m


def test_passive_dynamics_sums_the_links():
    params = RollatorParams()
    pd = passive_dynamics(params)
    links = link_inertias(params)
    assert pd.mass_kg == pytest.approx(sum(link.mass_kg for link in links))
    # By hand: 19 chassis + 2 x 1.5 wheels + 2 x (0.15 + 0.25) casters + 2 x 0.4 handles + 0.16.
    assert pd.mass_kg == pytest.approx(23.76)
    # b_l = 2 c_r / r^2 + 2 c_c / r_c^2 = 2 * 0.1 / 0.01 + 2 * 0.0366 / 0.075^2.
    assert pd.linear_damping_ns_per_m == pytest.approx(20.0 + 0.0732 / 0.005625)
    # m_eq adds 2 I / r^2 per wheel pair: solid discs, I / r^2 = m / 2.
    assert pd.equivalent_mass_kg == pytest.approx(23.76 + 1.5 + 0.25)
    assert pd.coulomb_force_n == pytest.approx(2 * 0.05 / 0.1)
    assert pd.terminal_speed_mps(20.0) == pytest.approx(19.0 / pd.linear_damping_ns_per_m)
    assert pd.terminal_speed_mps(0.5) == 0.0
    # Ballpark of the thesis' identified i-Walk (T-35, T-36).
    assert 20 < pd.equivalent_mass_kg < 30
    assert 25 < pd.linear_damping_ns_per_m < 40
    assert 3.0 < pd.equivalent_yaw_inertia_kgm2 < 5.5
    assert 4.0 < pd.angular_damping_nms < 12.0


def test_loaded_body_has_the_closed_form_mass_and_inertia():
    params = RollatorParams()
    pd = passive_dynamics(params)
    cid = p.connect(p.DIRECT)
    try:
        with urdf_file(params) as path:
            body = p.loadURDF(str(path), (0, 0, params.axle_height_m),
                              flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid)
        mass = 0.0
        yaw = 0.0
        for link in range(-1, p.getNumJoints(body, physicsClientId=cid)):
            info = p.getDynamicsInfo(body, link, physicsClientId=cid)
            if link == -1:
                com = p.getBasePositionAndOrientation(body, physicsClientId=cid)[0]
            else:
                com = p.getLinkState(body, link, physicsClientId=cid)[0]
            mass += info[0]
            yaw += info[2][2] + info[0] * (com[0] ** 2 + com[1] ** 2)
    finally:
        p.disconnect(physicsClientId=cid)
    assert mass == pytest.approx(pd.mass_kg)
    assert yaw == pytest.approx(pd.yaw_inertia_kgm2, rel=1e-6)


@pytest.mark.parametrize("field, value", [("track_m", -0.5), ("chassis_mass_kg", 0.0),
                                          ("caster_trail_m", math.nan),
                                          ("frame_size_m", (0.8, -0.5, 0.06))])
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ConfigError, match=field):
        RollatorParams(**{field: value})
