"""Machine-readable output of the commands (`--json`): strict JSON, one object.

JSON has no NaN or Infinity; Python's `json` writes them anyway by default, and strict readers
(jq, JavaScript, Go) then refuse the whole object. Non-finite numbers become `null`: a value
that is undefined (no clearance measured, a fit that did not converge) or beyond reach. The
keys that can carry one say so in CONTRACTS.md.
"""

from __future__ import annotations

import json
import math
from typing import Any

import typer


def finite_or_none(value: Any) -> Any:
    """`value` with every non-finite float, at any depth, replaced by None."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if hasattr(value, "item") and callable(value.item) and getattr(value, "ndim", 1) == 0:
        return finite_or_none(value.item())  # a numpy scalar
    return value


def echo_json(data: Any) -> None:
    """Print `data` as one line of strict JSON on stdout."""
    typer.echo(json.dumps(finite_or_none(data), allow_nan=False))
