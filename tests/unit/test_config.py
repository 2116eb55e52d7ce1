"""Configuration: SPEC defaults, the YAML loader's errors, params.yaml."""

from __future__ import annotations

import pytest

from walker.core.config import WalkerConfig, apply_params, config_from_dict, load_config
from walker.errors import ConfigError, WalkerError


def test_spec_defaults():
    c = WalkerConfig()
    assert c.admittance.mass_kg == 24.03 and c.admittance.linear_damping_ns_per_m == 33.33
    assert c.admittance.inertia_kgm2 == 4.15 and c.admittance.angular_damping_nms == 9.34
    assert c.damping.normal_ns_per_m == 26.33 and c.damping.idle_ns_per_m == 1033.33
    assert c.bundle.radii_m == (2.0, 4.0) and c.bundle.phi_max_rad == 1.2
    assert c.k_max == pytest.approx(1.2)
    assert c.wrench.handle_offset_m == 0.243 and c.wrench.window_samples == 20
    assert c.lidar.n_beams == 1081


def write(tmp_path, text):
    p = tmp_path / "walker.yaml"
    p.write_text(text)
    return p


def test_overlay_and_types(tmp_path):
    c = load_config(write(tmp_path, "bundle:\n  radii_m: [1.5, 3]\nvoting:\n  min_votes: 12\n"))
    assert c.bundle.radii_m == (1.5, 3.0) and c.voting.min_votes == 12.0
    assert c.grid == WalkerConfig().grid


def test_unknown_key_suggests(tmp_path):
    with pytest.raises(ConfigError, match=r"walker.yaml: voting: unknown key 'min_vote'; "
                                          r"did you mean 'min_votes'"):
        load_config(write(tmp_path, "voting:\n  min_vote: 3\n"))
    with pytest.raises(ConfigError, match="unknown key 'gird'; did you mean 'grid'"):
        load_config(write(tmp_path, "gird: {}\n"))


def test_wrong_type_names_key(tmp_path):
    with pytest.raises(ConfigError,
                       match=r"grid.unknown_is_obstacle: expected bool, got 'yes please'"):
        load_config(write(tmp_path, "grid:\n  unknown_is_obstacle: yes please\n"))
    with pytest.raises(ConfigError, match=r"admittance.integrator: expected one of 'zoh', 'euler'"):
        config_from_dict({"admittance": {"integrator": "rk4"}})


def test_bad_value_names_field():
    with pytest.raises(ConfigError, match=r"admittance.mass_kg must be a positive number, got -1"):
        config_from_dict({"admittance": {"mass_kg": -1}})


def test_malformed_yaml_names_file_and_line(tmp_path):
    with pytest.raises(ConfigError, match=r"walker.yaml: malformed YAML at line 3"):
        load_config(write(tmp_path, "grid:\n  - [\n"))


def test_missing_file(tmp_path):
    with pytest.raises(ConfigError, match="cannot read"):
        load_config(tmp_path / "nope.yaml")


def test_errors_are_walker_and_value_errors():
    assert issubclass(ConfigError, WalkerError) and issubclass(ConfigError, ValueError)


def test_params_file(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("admittance:\n  mass_kg: 20.5\n  linear_damping_ns_per_m: 30\n"
                 "  inertia_kgm2: 4.0\n  angular_damping_nms: 9.0\n")
    c = apply_params(WalkerConfig(), p)
    assert (c.admittance.mass_kg, c.admittance.linear_damping_ns_per_m) == (20.5, 30.0)
    assert c.admittance.integrator == "zoh"
    p.write_text("admittance:\n  mass: 20\n")
    with pytest.raises(ConfigError, match="unknown key 'mass'; did you mean 'mass_kg'"):
        apply_params(WalkerConfig(), p)


def test_other_sections_of_a_params_file_are_applied_or_refused(tmp_path):
    p = tmp_path / "params.yaml"
    p.write_text("admittance:\n  mass_kg: 20.5\ngrid:\n  resolution_m: 0.1\n")
    c = apply_params(WalkerConfig(), p)
    assert c.grid.resolution_m == 0.1 and c.admittance.mass_kg == 20.5
    assert c.grid.lidar_x_m == WalkerConfig().grid.lidar_x_m  # the rest of the section is kept
    p.write_text("admittance:\n  mass_kg: 20.5\ngird:\n  resolution_m: 0.1\n")
    with pytest.raises(ConfigError, match="unknown section 'gird'; did you mean 'grid'"):
        apply_params(WalkerConfig(), p)
    p.write_text("admittance:\n  mass_kg: 20.5\nk_max: 2\n")
    with pytest.raises(ConfigError, match="unknown section 'k_max'"):
        apply_params(WalkerConfig(), p)


def test_a_planner_too_fine_to_build_is_refused_with_its_bound():
    from walker.core.config import BundleConfig

    with pytest.raises(ConfigError, match=r"about 14,544,182 path samples, beyond the bound "
                                          r"500,000"):
        BundleConfig(endpoint_spacing_m=0.0001)
    BundleConfig(endpoint_spacing_m=0.02, sample_step_m=0.02)  # finer than the default: fine
