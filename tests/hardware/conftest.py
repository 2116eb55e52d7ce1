"""Shared fixtures for the driver-against-emulator tests (SPEC 11)."""

from __future__ import annotations

import itertools
import os
import sys
import uuid

import pytest

# loop_rig.py (the helpers of test_run_loop*.py) is imported by name from this folder; the
# emulators are part of the package (walker.hardware.emulators).
sys.path.insert(0, os.path.dirname(__file__))

_channels = itertools.count()


@pytest.fixture
def can_channel() -> str:
    """A python-can `virtual` channel name no other test shares."""
    pytest.importorskip("can", reason="python-can is not installed (walker[hardware])")
    pytest.importorskip("canopen", reason="canopen is not installed (walker[hardware])")
    return f"walker-test-{uuid.uuid4().hex[:8]}-{next(_channels)}"
