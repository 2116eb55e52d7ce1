"""Machine-readable output of the commands (`--json`): strict JSON, one object.

JSON has no NaN or Infinity; Python's `json` writes them anyway by default, and strict readers
(jq, JavaScript, Go) then refuse the whole object. Non-finite numbers become `null`: a value
that is undefined (no clearance measured, a fit that did not converge) or beyond reach. The
keys that can carry one say so in CONTRACTS.md.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any

import typer
from rich.console import Console
from rich.table import Table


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


PIPED_WIDTH = 200  # columns of a table written to a file or a pipe (rich would assume 80)


class TableConsole(Console):
    """A console for result tables that never cuts a value to "…".

    Every column of a printed table folds what does not fit onto the next line instead of
    cutting it (rich's default), so an 80-column terminal shows every digit. Piped or written
    to a file, where no terminal sets the width, the width is `PIPED_WIDTH` unless COLUMNS
    says otherwise, so a table keeps its one line per row.
    """

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        if not self.is_terminal and "COLUMNS" not in os.environ and "width" not in kwargs:
            self.width = PIPED_WIDTH

    def print(self, *objects: Any, **kwargs: Any) -> None:  # type: ignore[override]
        for obj in objects:
            if isinstance(obj, Table):
                for column in obj.columns:
                    column.overflow = "fold"
                    column.no_wrap = False
        super().print(*objects, **kwargs)


CONTROLLER_HELP = ("Controller: iwalk (default), admittance (no planner), dwa (dynamic window), "
                   "or package.module:Class (SPEC 16); the shield and gates apply to every one.")


def checked_controller(spec: str) -> str:
    """`--controller` as given, once its class imports (a clear error before any run)."""
    from walker.control.loading import controller_class

    controller_class(spec)
    return spec
