"""An on-disk cache of the planner's precomputed geometry, per configuration (SPEC 5-6, 6.1;
SPEC 14).

The planner's geometry (the path bundles and, per grid cell, the first sample of every path the
cell blocks; the same for the tight-space level) depends only on the configuration, and takes a
few hundred milliseconds to compute: inside the run's clock of every `walker sim`, and once in
every battery worker. It is computed once per configuration and kept as one uncompressed `.npz`
file, which loads in milliseconds.

Where: `$WALKER_CACHE_DIR` if set, else `$XDG_CACHE_HOME/walker`, else `~/.cache/walker`. An
empty `WALKER_CACHE_DIR` turns the cache off.

The file name holds a hash of the configuration and of the source of the modules that compute
the geometry (`walker.core.bundle`, `walker.core.grid`, `walker.core.tight`), so an edited
computation never reads a stale table. A file that cannot be read, or whose arrays do not fit,
is recomputed and replaced; a cache directory that cannot be written only costs the
computation. Files are written to a temporary name and renamed, so concurrent workers never
read half a file. At most `MAX_FILES` files are kept.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import zipfile
from collections.abc import Callable
from dataclasses import astuple, fields
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
from numpy.typing import NDArray

from walker.core import bundle as bundle_module
from walker.core import grid as grid_module
from walker.core.bundle import PathBundle
from walker.core.config import BundleConfig, GridConfig
from walker.core.grid import GridGeometry

FORMAT = 2
MAX_FILES = 8
"""Files kept: writing one more removes the least recently written (each is a few MB)."""
_BUNDLE_ARRAYS = tuple(f.name for f in fields(PathBundle) if f.name != "radius_m")
_GEOMETRY_ARRAYS = ("centres_m", "in_footprint", "centre_dist_m", "near_paths")

Arrays = dict[str, NDArray[Any]]
T = TypeVar("T")


def cache_dir() -> Path | None:
    """The cache folder (module docstring), or None when turned off."""
    given = os.environ.get("WALKER_CACHE_DIR")
    if given is not None:
        return Path(given) if given else None
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "walker"


def _source_bytes() -> bytes:
    from walker.core import tight as tight_module  # imports this module's users' code only

    return b"".join(Path(m.__file__ or "").read_bytes()
                    for m in (bundle_module, grid_module, tight_module))


def cached(kind: str, settings: tuple[Any, ...], compute: Callable[[], T],
           to_arrays: Callable[[T], Arrays], from_arrays: Callable[[Arrays], T | None]) -> T:
    """A geometry from the cache, or `compute`d and cached.

    Args:
        kind: names the file ("planner-geometry", "tight-geometry").
        settings: every configuration value the geometry depends on (hashed into the name).
        compute: makes the geometry.
        to_arrays, from_arrays: the geometry as named arrays and back; `from_arrays` returns
            None for arrays that do not fit (the file is then recomputed).
    """
    folder = cache_dir()
    if folder is None:
        return compute()
    h = hashlib.sha256(f"{FORMAT} {kind} {settings!r}".encode())
    h.update(_source_bytes())
    path = folder / f"{kind}-{h.hexdigest()[:24]}.npz"
    if path.exists():
        found = _load(path, from_arrays)
        if found is not None:
            return found
    value = compute()
    try:
        _save(path, to_arrays(value))
    except OSError:
        pass  # a read-only or full disk: the computed geometry is as good
    return value


def _load(path: Path, from_arrays: Callable[[Arrays], T | None]) -> T | None:
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
        return from_arrays(arrays)
    except (OSError, KeyError, ValueError, TypeError, IndexError, zipfile.BadZipFile,
            EOFError):
        return None


def _save(path: Path, arrays: Arrays) -> None:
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
    others = [f for f in kept.parent.glob("*-geometry-*.npz") if f != kept]
    for old in sorted(others, key=_mtime, reverse=True)[MAX_FILES - 1:]:
        old.unlink(missing_ok=True)


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return 0.0  # removed meanwhile by another process


# -- the planner geometry ---------------------------------------------------------------------

def bundle_arrays(b: PathBundle, suffix: str) -> Arrays:
    """A bundle as named arrays (`bundle_from_arrays` reads them back)."""
    out: Arrays = {f"radius_m{suffix}": np.array([b.radius_m])}
    out.update({f"{name}{suffix}": getattr(b, name) for name in _BUNDLE_ARRAYS})
    return out


def bundle_from_arrays(a: Arrays, suffix: str) -> PathBundle:
    return PathBundle(radius_m=float(a[f"radius_m{suffix}"][0]),
                      **{name: a[f"{name}{suffix}"] for name in _BUNDLE_ARRAYS})


def _grid_arrays(g: GridGeometry) -> Arrays:
    arrays: Arrays = {"scalars": np.array([g.x0_m, g.y0_m, g.nx, g.ny, len(g.bundles)],
                                          dtype=np.float64)}
    arrays.update({name: getattr(g, name) for name in _GEOMETRY_ARRAYS})
    for i, b in enumerate(g.bundles):
        arrays[f"first_hit_{i}"] = g.first_hit[i]
        arrays.update(bundle_arrays(b, f"_{i}"))
    return arrays


def _grid_from_arrays(a: Arrays, grid: GridConfig, bundle: BundleConfig) -> GridGeometry | None:
    x0, y0, nx, ny, n = (float(v) for v in a["scalars"])
    bundles = tuple(bundle_from_arrays(a, f"_{i}") for i in range(int(n)))
    if tuple(b.radius_m for b in bundles) != tuple(float(r) for r in bundle.radii_m):
        return None
    n_cells = int(nx) * int(ny)
    first_hit = tuple(a[f"first_hit_{i}"] for i in range(int(n)))
    if any(t.shape != (n_cells, b.n_paths) for t, b in zip(first_hit, bundles, strict=True)):
        return None
    if a["centres_m"].shape != (n_cells, 2):
        return None
    return GridGeometry(config=grid, bundles=bundles, x0_m=x0, y0_m=y0, nx=int(nx), ny=int(ny),
                        first_hit=first_hit, **{name: a[name] for name in _GEOMETRY_ARRAYS})


def cached_geometry(grid: GridConfig, bundle: BundleConfig,
                    compute: Callable[[GridConfig, BundleConfig], GridGeometry]) -> GridGeometry:
    """The planner geometry of a configuration from the cache, or `compute`d and cached."""
    return cached("planner-geometry", (astuple(grid), astuple(bundle)),
                  lambda: compute(grid, bundle), _grid_arrays,
                  lambda a: _grid_from_arrays(a, grid, bundle))
