"""The on-disk planner-geometry cache: the same tables as computing them, one file per
configuration, damaged files recomputed, and no cache when turned off."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from walker.core import geometry_cache
from walker.core.config import WalkerConfig
from walker.core.controller import compute_planner_geometry
from walker.core.geometry_cache import MAX_FILES, cache_dir, cached_geometry

CFG = WalkerConfig()


def assert_same_geometry(a, b):
    assert (a.x0_m, a.y0_m, a.nx, a.ny, a.config) == (b.x0_m, b.y0_m, b.nx, b.ny, b.config)
    for name in ("centres_m", "in_footprint", "centre_dist_m", "near_paths"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    for ta, tb in zip(a.first_hit, b.first_hit, strict=True):
        assert ta.dtype == tb.dtype
        np.testing.assert_array_equal(ta, tb)
    for ba, bb in zip(a.bundles, b.bundles, strict=True):
        assert ba.radius_m == bb.radius_m
        for f in dataclasses.fields(ba):
            np.testing.assert_array_equal(getattr(ba, f.name), getattr(bb, f.name))


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("WALKER_CACHE_DIR", str(tmp_path))
    calls = []

    def compute(grid, bundle):
        calls.append((grid, bundle))
        return compute_planner_geometry(grid, bundle)

    return tmp_path, compute, calls


def test_the_second_process_loads_what_the_first_computed(cache):
    folder, compute, calls = cache
    first = cached_geometry(CFG.grid, CFG.bundle, compute)
    assert len(calls) == 1 and len(list(folder.glob("*.npz"))) == 1
    again = cached_geometry(CFG.grid, CFG.bundle, compute)
    assert len(calls) == 1  # loaded, not computed
    assert_same_geometry(again, first)
    assert_same_geometry(again, compute_planner_geometry(CFG.grid, CFG.bundle))


def test_each_configuration_has_its_own_file(cache):
    folder, compute, calls = cache
    other = dataclasses.replace(CFG.bundle, radii_m=(1.0, 2.0))
    a = cached_geometry(CFG.grid, CFG.bundle, compute)
    b = cached_geometry(CFG.grid, other, compute)
    assert len(calls) == 2 and len(list(folder.glob("*.npz"))) == 2
    assert [x.radius_m for x in b.bundles] == [1.0, 2.0]
    assert [x.radius_m for x in a.bundles] == [2.0, 4.0]


@pytest.mark.parametrize("damage", [b"", b"not a zip file", None])
def test_a_damaged_file_is_recomputed_and_replaced(cache, damage):
    folder, compute, calls = cache
    cached_geometry(CFG.grid, CFG.bundle, compute)
    (path,) = folder.glob("*.npz")
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2] if damage is None else damage)
    g = cached_geometry(CFG.grid, CFG.bundle, compute)
    assert len(calls) == 2
    assert_same_geometry(g, compute_planner_geometry(CFG.grid, CFG.bundle))
    assert path.read_bytes() == data  # rewritten whole


def test_an_empty_cache_dir_turns_the_cache_off(tmp_path, monkeypatch):
    monkeypatch.setenv("WALKER_CACHE_DIR", "")
    monkeypatch.chdir(tmp_path)
    assert cache_dir() is None
    cached_geometry(CFG.grid, CFG.bundle, compute_planner_geometry)
    assert list(tmp_path.iterdir()) == []


def test_xdg_cache_home_is_used_when_no_walker_dir_is_set(tmp_path, monkeypatch):
    monkeypatch.delenv("WALKER_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "walker"


def test_a_save_that_fails_leaves_no_file_and_returns_the_geometry(cache, monkeypatch):
    folder, compute, _ = cache

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(geometry_cache.np, "savez", full_disk)
    g = cached_geometry(CFG.grid, CFG.bundle, compute)
    assert g.nx > 0 and list(folder.iterdir()) == []


def test_old_configurations_are_pruned(cache):
    folder, compute, _ = cache
    for k in range(MAX_FILES + 2):
        cached_geometry(CFG.grid, dataclasses.replace(CFG.bundle, radii_m=(1.0 + 0.1 * k,)),
                        compute)
    assert len(list(folder.glob("*.npz"))) == MAX_FILES
    newest = dataclasses.replace(CFG.bundle, radii_m=(1.0 + 0.1 * (MAX_FILES + 1),))
    calls_before = len(cache[2])
    cached_geometry(CFG.grid, newest, compute)
    assert len(cache[2]) == calls_before  # the one just written is kept
