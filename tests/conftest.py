"""Suite-wide set-up: the planner-geometry cache of this run lives in a folder of its own, so
tests neither read a developer's cache nor leave files in it (child processes inherit it)."""

from __future__ import annotations

import os
import shutil
import tempfile

_CACHE = tempfile.mkdtemp(prefix="walker-test-cache-")


def pytest_configure(config):  # noqa: ARG001 - pytest's hook signature
    os.environ.setdefault("WALKER_CACHE_DIR", _CACHE)


def pytest_unconfigure(config):  # noqa: ARG001
    shutil.rmtree(_CACHE, ignore_errors=True)
