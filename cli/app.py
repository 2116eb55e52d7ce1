"""The `walker` command: composes one module per command.

Errors a user can cause are `WalkerError`s: they become one red line on stderr and exit code 2
(CONTRACTS.md); a runtime fault (`HardwareError`, `SimulationError`) exits 3. Anything else is a
bug and keeps its traceback.
"""

from __future__ import annotations

import sys

import typer
from typer.core import TyperGroup

from walker.errors import HardwareError, SimulationError, WalkerError

# typer re-exports BadParameter but not its bases; find them through it, whichever click
# (the package, or the copy recent typer vendors) is underneath.
UsageError = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "UsageError")
ClickException = next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def _flags_without_a_type() -> None:
    """Help shows a flag as `--json`, not `--json <bool>` (typer 0.29 prints the type of every
    option, flags included, and `--json true` is then refused as an extra argument)."""
    option = getattr(typer.core, "TyperOption", None)
    shown = getattr(option, "display_type_rich", None)
    if shown is None or getattr(shown, "_walker_flags", False):
        return

    def display_type_rich(self, ctx):  # type: ignore[no-untyped-def]
        return None if getattr(self, "is_flag", False) else shown(self, ctx)

    display_type_rich._walker_flags = True  # type: ignore[attr-defined]
    option.display_type_rich = display_type_rich  # type: ignore[union-attr]


_flags_without_a_type()


def error_exit(exc: WalkerError) -> int:
    """Print a WalkerError as one line on stderr and return its exit code."""
    from rich.console import Console
    from rich.markup import escape

    # Messages carry file names and hints like walker[plot]: never read them as markup.
    Console(stderr=True, highlight=False, soft_wrap=True).print(
        f"[bold red]error:[/] {escape(str(exc))}", markup=True
    )
    return 3 if isinstance(exc, (HardwareError, SimulationError)) else 2


class WalkerGroup(TyperGroup):
    """Root group: a WalkerError anywhere below it, or a usage error, becomes one line on
    stderr and exit code 2 (CONTRACTS.md), instead of a traceback or a boxed panel."""

    def invoke(self, ctx):  # type: ignore[no-untyped-def]
        try:
            return super().invoke(ctx)
        except WalkerError as exc:
            raise typer.Exit(error_exit(exc)) from None

    def main(self, args=None, prog_name=None, complete_var=None,  # type: ignore[no-untyped-def]
             standalone_mode=True, **extra):
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        try:
            rv = super().main(args, prog_name, complete_var, standalone_mode=False, **extra)
        except UsageError as exc:
            if not exc.format_message():  # bare `walker` (or a group): the usage is printed
                sys.exit(0)
            where = exc.ctx.command_path if exc.ctx is not None else "walker"
            print(f"error: {exc.format_message()} (see '{where} --help')", file=sys.stderr)
            sys.exit(exc.exit_code)
        except ClickException as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except typer.Abort:
            print("aborted", file=sys.stderr)
            sys.exit(130)
        except KeyboardInterrupt:  # Ctrl-C before a command installed its own handler
            print("interrupted", file=sys.stderr)
            sys.exit(130)
        sys.exit(rv if isinstance(rv, int) else 0)


app = typer.Typer(
    cls=WalkerGroup,
    name="walker",
    help="Admittance control, local planning and physics-in-the-loop tests for smart rollators.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            typer.echo(f"walker {version('walker')}")
        except PackageNotFoundError:  # run from a source tree that was never installed
            typer.echo("walker (not installed)")
        raise typer.Exit(0)


@app.callback()
def _root(version: bool = typer.Option(False, "--version", is_eager=True, callback=_version,
                                        help="Print the version and exit.")) -> None:
    """Admittance control, local planning and physics-in-the-loop tests for smart rollators."""


def _register() -> None:
    # Imported here so `walker --help` stays the only place that loads every command.
    from walker.cli import config_cmd, plan

    app.command("plan")(plan.plan)
    app.add_typer(config_cmd.app, name="config")
    for optional in ("sim", "identify", "run", "log", "replay"):
        try:
            module = __import__(f"walker.cli.{optional}_cmd", fromlist=["register"])
        except ModuleNotFoundError as exc:
            if exc.name != f"walker.cli.{optional}_cmd":
                raise
            continue
        module.register(app)


_register()


def main() -> None:
    """Console-script entry point."""
    app()
