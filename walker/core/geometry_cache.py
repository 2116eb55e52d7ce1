"""An on-disk cache of the planner geometry, per configuration (SPEC 5-6 geometry; SPEC 14).

The planner's geometry (the path bundles and, per grid cell, the first sample of every path the
cell blocks) depends only on the grid and bundle configuration, and takes a few hundred
milliseconds to compute: inside the run's clock of every `walker sim`, and once in every battery
worker. It is computed once per configuration and kept as one uncompressed `.npz` file, which
loads in milliseconds.

Where: `$WALKER_CACHE_DIR` if set, else `$XDG_CACHE_HOME/walker`, else `~/.cache/walker`. An
empty `WALKER_CACHE_DIR` turns the cache off.

The file name holds a hash of the configuration and of the source of the modules that compute
the geometry (`walker.core.bundle`, `walker.core.grid`), so an edited computation never reads a
stale table. A file that cannot be read, or whose arrays do not have the expected shapes, is
recomputed and replaced; a cache directory that cannot be written only costs the computation.
At most `MAX_FILES` configurations are kept.
Files are written to a temporary name and renamed, so concurrent workers never read half a
file.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import astuple, fields
from pathlib import Path

import numpy as np

from walker.core import bundle as bundle_module
from walker.core import grid as grid_module
from walker.core.bundle import PathBundle
from walker.core.config import BundleConfig, GridConfig
from walker.core.grid import GridGeometry

FORMAT = 1
MAX_FILES = 8
"""Configurations kept: writing one more removes the least recently written (each is ~6 MB)."""
_BUNDLE_ARRAYS = tuple(f.name for f in fields(PathBundle) if f.name != "radius_m")
_GEOMETRY_ARRAYS = ("centres_m", "in_footprint", "centre_dist_m", "near_paths")


def cache_dir() -> Path | None:
    """The cache folder (module docstring), or None when turned off."""
    given = os.environ.get("WALKER_CACHE_DIR")
    if given is not None:
        return Path(given) if given else None
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "walker"


def _key(grid: GridConfig, bundle: BundleConfig) -> str:
    h = hashlib.sha256(f"{FORMAT} {astuple(grid)!r} {astuple(bundle)!r}".encode())
    for module in (bundle_module, grid_module):
        h.update(Path(module.__file__ or "").read_bytes())
    return h.hexdigest()[:24]


def _save(path: Path, g: GridGeometry) -> None:
    arrays: dict[str, np.ndarray] = {
        "scalars": np.array([g.x0_m, g.y0_m, g.nx, g.ny], dtype=np.float64),
        "radii": np.array([b.radius_m for b in g.bundles]),
    }
    arrays.update({name: getattr(g, name) for name in _GEOMETRY_ARRAYS})
    for i, b in enumerate(g.bundles):
        arrays[f"first_hit_{i}"] = g.first_hit[i]
        arrays.update({f"{name}_{i}": getattr(b, name) for name in _BUNDLE_ARRAYS})
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.stem, suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    _prune(path)


def _prune(kept: Path) -> None:
    others = [f for f in kept.parent.glob("planner-geometry-*.npz") if f != kept]
    for old in sorted(others, key=_mtime, reverse=True)[MAX_FILES - 1:]:
        old.unlink(missing_ok=True)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0  # removed meanwhile by another process


def _load(path: Path, grid: GridConfig, bundle: BundleConfig) -> GridGeometry | None:
    """The cached geometry, or None if the file is missing or does not fit the configuration."""
    try:
        with np.load(path, allow_pickle=False) as data:
            x0, y0, nx, ny = (float(v) for v in data["scalars"])
            radii = tuple(float(r) for r in data["radii"])
            if radii != tuple(float(r) for r in bundle.radii_m):
                return None
            bundles = tuple(
                PathBundle(radius_m=r, **{name: data[f"{name}_{i}"] for name in _BUNDLE_ARRAYS})
                for i, r in enumerate(radii))
            n_cells = int(nx) * int(ny)
            first_hit = tuple(data[f"first_hit_{i}"] for i in range(len(radii)))
            if any(t.shape != (n_cells, b.n_paths) for t, b in zip(first_hit, bundles,
                                                                     strict=True)):
                return None
            geo = {name: data[name] for name in _GEOMETRY_ARRAYS}
    except (OSError, KeyError, ValueError, zipfile.BadZipFile, EOFError):
        return None
    if geo["centres_m"].shape != (n_cells, 2):
        return None
    return GridGeometry(config=grid, bundles=bundles, x0_m=x0, y0_m=y0, nx=int(nx), ny=int(ny),
                        first_hit=first_hit, **geo)


def cached_geometry(grid: GridConfig, bundle: BundleConfig,
                    compute: Callable[[GridConfig, BundleConfig], GridGeometry]) -> GridGeometry:
    """The geometry of a configuration from the cache, or `compute`d and cached."""
    folder = cache_dir()
    if folder is None:
        return compute(grid, bundle)
    path = folder / f"planner-geometry-{_key(grid, bundle)}.npz"
    found = _load(path, grid, bundle) if path.exists() else None
    if found is not None:
        return found
    g = compute(grid, bundle)
    try:
        _save(path, g)
    except OSError:
        pass  # a read-only or full disk: the computed geometry is as good
    return g
