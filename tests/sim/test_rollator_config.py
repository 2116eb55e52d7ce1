"""The simulated rollator's parameters give the controller its robot facts (SPEC 14)."""

from __future__ import annotations

import dataclasses

from walker.core.config import WalkerConfig
from walker.sim.rollator_params import RollatorParams, controller_config


def test_the_defaults_agree_so_nothing_changes():
    assert controller_config(RollatorParams(), WalkerConfig()) == WalkerConfig()


def test_handle_offset_and_lidar_mount_follow_the_rollator():
    params = dataclasses.replace(RollatorParams(), handle_offset_m=0.30, lidar_x_m=0.55,
                                 lidar_y_m=0.02, lidar_yaw_rad=0.1)
    cfg = controller_config(params, WalkerConfig())
    assert cfg.wrench.handle_offset_m == 0.30
    assert (cfg.grid.lidar_x_m, cfg.grid.lidar_y_m, cfg.grid.lidar_yaw_rad) == (0.55, 0.02, 0.1)


def test_the_shield_footprint_grows_to_enclose_a_bigger_frame():
    # A frame 1.0 m long centred 0.40 m ahead of the axle, 0.70 m wide: x -0.10..0.90, y +-0.35.
    params = dataclasses.replace(RollatorParams(), frame_center_m=(0.40, 0.0, 0.22),
                                 frame_size_m=(1.0, 0.70, 0.06))
    shield = controller_config(params, WalkerConfig()).shield
    assert shield.footprint_front_m == 0.90
    assert shield.footprint_rear_m == WalkerConfig().shield.footprint_rear_m  # -0.13 < -0.10
    assert shield.footprint_half_width_m == 0.35
