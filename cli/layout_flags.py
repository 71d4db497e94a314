"""The layout-engine flags ``predict`` and ``batch`` share, declared once, and the one
``LayoutOptions`` they build.

``with_layout_flags(command)`` gives a command with a keyword-only parameter
``options: LayoutOptions`` one typer option per ``LAYOUT_FLAGS`` entry in its place; typer reads
the signature, and the command is called with the ``LayoutOptions`` built from them (a bad value
is a stderr message and exit 2, before the command runs).
"""

from __future__ import annotations

import functools
import inspect
from pathlib import Path
from typing import Annotated, Any, Callable, Optional

import typer

from seg2reg.cli.console import ALIGN_HELP, PLAN_SOURCE_HELP, VIEWS_HELP, Views, exit_on_error
from seg2reg.service.core.options import (
    DEFAULT_ALIGN,
    DEFAULT_CAMERA_HEIGHT_M,
    DEFAULT_PLAN_SOURCE,
    DEFAULT_POLYGON,
    DEFAULT_SIMPLIFY_M,
    AlignMode,
    LayoutOptions,
    PlanSource,
    PolygonKind,
)

ModelPath = Annotated[
    Optional[Path], typer.Option("--model", "-m", help="Seg2Reg ONNX model (default: the bundled one).")
]
"""``--model``/``-m`` of the commands that run the predictor."""

_SIMPLIFY_HELP = "Floor-polygon simplification tolerance, metres (0: every vertex)."
_POLYGON_HELP = "walls: the room's corners, fitted with straight walls; raw: the rendered polygon."

LAYOUT_FLAGS: dict[str, tuple[str, Any, Any]] = {
    "camera_height": (
        "camera_height_m",
        Annotated[float, typer.Option(help="Camera-to-floor distance, metres; sets the scale.")],
        DEFAULT_CAMERA_HEIGHT_M,
    ),
    "secondary": (
        "secondary",
        Annotated[bool, typer.Option("--secondary/--no-secondary", help="Render secondary cameras (hidden walls).")],
        True,
    ),
    "views": ("test_time_views", Annotated[Views, typer.Option(help=VIEWS_HELP)], 1),
    "plan_source": ("plan_source", Annotated[PlanSource, typer.Option(help=PLAN_SOURCE_HELP)], DEFAULT_PLAN_SOURCE),
    "include_primary": (
        "include_primary",
        Annotated[bool, typer.Option(help="Add the primary-camera polygon to each layout (JSON, table row).")],
        False,
    ),
    "simplify": (
        "simplify_m",
        Annotated[float, typer.Option(min=0.0, help=_SIMPLIFY_HELP)],
        DEFAULT_SIMPLIFY_M,
    ),
    "polygon": ("polygon", Annotated[PolygonKind, typer.Option(help=_POLYGON_HELP)], DEFAULT_POLYGON),
    "align": ("align", Annotated[AlignMode, typer.Option(help=ALIGN_HELP)], DEFAULT_ALIGN),
}
"""Flag parameter → (its ``LayoutOptions`` field, its typer annotation, its default)."""


def layout_options(**flags: Any) -> LayoutOptions:
    """The ``LayoutOptions`` of the ``LAYOUT_FLAGS`` values (by parameter name)."""
    return LayoutOptions(**{LAYOUT_FLAGS[name][0]: value for name, value in flags.items()})


def with_layout_flags(command: Callable[..., None]) -> Callable[..., None]:
    """``command`` with the ``LAYOUT_FLAGS`` options in place of its ``options`` parameter (module docstring)."""
    signature = inspect.signature(command)
    flags = [
        inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default, annotation=annotation)
        for name, (_, annotation, default) in LAYOUT_FLAGS.items()
    ]
    declared = list(signature.parameters.values())
    at = [p.name for p in declared].index("options")
    if declared[at].kind is not inspect.Parameter.KEYWORD_ONLY:
        raise TypeError(f"{command.__name__}: options must be keyword-only (after a bare *)")

    @functools.wraps(command)
    def run(*args: Any, **kwargs: Any) -> None:
        with exit_on_error():
            options = layout_options(**{name: kwargs.pop(name) for name in LAYOUT_FLAGS})
        command(*args, options=options, **kwargs)

    run.__signature__ = signature.replace(parameters=[*declared[:at], *flags, *declared[at + 1 :]])  # type: ignore[attr-defined]
    return run
