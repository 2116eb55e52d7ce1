"""`walker config show`: print the effective configuration (defaults overlaid by files)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
import yaml

from walker.cli.output import TableConsole
from walker.core.config import apply_params, config_to_dict, load_config

app = typer.Typer(help="Inspect the controller configuration.", no_args_is_help=True)


@app.command("show")
def show(
    config: Annotated[
        Path | None, typer.Option("--config", "-c", help="Configuration YAML to overlay.")
    ] = None,
    params: Annotated[
        Path | None, typer.Option("--params", help="Admittance params.yaml to apply.")
    ] = None,
    as_yaml: Annotated[bool, typer.Option("--yaml", help="Print YAML instead of a table.")] = False,
) -> None:
    """Print the effective configuration: SPEC defaults, then --config, then --params."""
    cfg = load_config(config)
    if params is not None:
        cfg = apply_params(cfg, params)
    data = config_to_dict(cfg)
    if as_yaml:
        typer.echo(yaml.safe_dump(data, sort_keys=False), nl=False)
        return
    from rich.table import Table

    table = Table(title="walker configuration", show_lines=False)
    table.add_column("section", style="cyan")
    table.add_column("key")
    table.add_column("value", justify="right", style="green")
    for section, values in data.items():
        for i, (key, value) in enumerate(values.items()):
            shown = repr(value) if isinstance(value, str) else str(value)
            table.add_row(section if i == 0 else "", key, shown)
    TableConsole().print(table)
