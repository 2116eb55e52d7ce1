"""`walker plan`: one planning cycle on a scan cast from a map (CONTRACTS.md)."""

from __future__ import annotations


def plan() -> None:
    """One controller planning cycle on a lidar scan cast from a map at a pose."""
    raise NotImplementedError
