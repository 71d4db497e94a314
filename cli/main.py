"""The ``seg2reg`` console script.

Each command lives in its own module of this package exposing ``register(app)``;
``COMMAND_MODULES`` lists them in help order.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version
from typing import Optional

import typer
import typer.core

COMMAND_MODULES: tuple[str, ...] = (
    "predict",
    "batch",
    "evaluate",
    "compare",
    "serve",
    "synth",
    "export_onnx",
    "train",
    "finetune",
)

app = typer.Typer(
    name="seg2reg",
    help="360° room layout from one equirectangular panorama (Seg2Reg).",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _hide_flag_types() -> None:
    """Rich help without a ``<bool>`` type beside a flag (``--help``, ``--version``, ``--secondary/--no-secondary``).

    typer 0.29 prints every option's type in the rich help, flags included, though a flag takes
    no value; its plain (click) help already leaves the flags' type out, and so does this.
    """
    option = typer.core.TyperOption
    shown = option.display_type_rich
    if getattr(shown, "hides_flags", False):
        return

    def display_type_rich(self: typer.core.TyperOption, ctx: object) -> Optional[str]:
        return None if self.is_flag else shown(self, ctx)

    display_type_rich.hides_flags = True  # type: ignore[attr-defined]
    option.display_type_rich = display_type_rich  # type: ignore[method-assign]


_hide_flag_types()


def _package_version() -> str:
    try:
        return version("seg2reg")
    except PackageNotFoundError:
        return "unknown (not installed)"


def _print_version(value: bool) -> None:
    if value:
        typer.echo(f"seg2reg {_package_version()}")
        raise typer.Exit()


@app.callback()
def _root(
    show_version: Optional[bool] = typer.Option(
        None, "--version", callback=_print_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """360° room layout from one equirectangular panorama (Seg2Reg)."""


for _name in COMMAND_MODULES:
    importlib.import_module(f"seg2reg.cli.{_name}").register(app)


def main() -> None:
    """Console-script entry point."""
    app()
