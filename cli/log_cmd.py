"""`walker log recover DIR`: make a run log whose writer died a complete bag (SPEC 1 run log).

A run log is a complete ROS 2 bag after every flush, so a killed `walker run --log` or
`walker sim --log` leaves one that readers open up to its last flush. `recover` repairs what a
kill inside a flush (or an earlier walker version) can leave, as `ros2 bag reindex` does:
`metadata.yaml` rewritten from the file's index, or a new MCAP file from its complete chunks
(`walker.io.log_recover.recover_run_log`). Topic counts go to stdout as a table (`--json`: one
object); what was done goes to stderr.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from walker.cli.output import TableConsole, echo_json

app = typer.Typer(help="Inspect and repair run logs (ROS 2 bags in MCAP storage).",
                  no_args_is_help=True)

_DONE = {
    "complete": "complete, nothing to repair",
    "reindexed": "reindexed (metadata.yaml rewritten from the MCAP index)",
    "rebuilt": "rebuilt from its complete chunks",
}


@app.command("recover")
def recover(
    directory: Annotated[Path, typer.Argument(help="The run log folder (metadata.yaml and "
                                              "its .mcap file).", show_default=False)],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print one JSON object on stdout, nothing else.")
    ] = False,
) -> None:
    """Make a run log left by a killed writer a complete ROS 2 bag (like ros2 bag reindex)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    from walker.io.log_recover import recover_run_log

    result = recover_run_log(directory)
    if as_json:
        echo_json({"path": str(result.path), "action": result.action,
                   "message_count": result.message_count, "topics": result.topics,
                   "bytes_dropped": result.bytes_dropped})
        return
    err = Console(stderr=True, highlight=False, soft_wrap=True)
    dropped = (f"; {result.bytes_dropped} bytes of an unfinished tail dropped"
               if result.bytes_dropped else "")
    err.print(f"{escape(str(result.path))}: {_DONE[result.action]}: "
              f"{result.message_count} messages on {len(result.topics)} topics{dropped}")
    table = Table(title=f"run log {escape(result.path.name)}")
    table.add_column("topic", style="cyan")
    table.add_column("messages", justify="right", style="green")
    for topic, count in sorted(result.topics.items()):
        table.add_row(escape(topic), str(count))
    TableConsole().print(table)


def register(root: typer.Typer) -> None:
    """Add `walker log` to the root app (called by `walker.cli.app`)."""
    root.add_typer(app, name="log")
