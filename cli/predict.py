"""``seg2reg predict``: the layout JSON of one or more panoramas.

One image: ``--out`` is the JSON file (or an existing directory to write ``<stem>.json``
into). Several images: ``--out`` is a directory receiving one ``<stem>.json`` per image.
The JSON is ``seg2reg.service.schemas.LayoutResponse``, the document ``POST /layout``
returns. Every file is written atomically (temporary file in the same directory, then
``os.replace``); an image that fails gets an ``error: ...`` line on stderr and no file,
the others are still processed, and the exit status is non-zero. A layout whose floor and
ceiling reads disagree (``plane_agreement`` below ``DEFAULT_MIN_PLANE_AGREEMENT``) is written
with a ``warning: ...`` line on stderr: it is usually wrong (a tilted panorama, several rooms).
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from seg2reg.cli.console import (
    EXIT_BAD_INPUT,
    PLAN_SOURCE_HELP,
    VIEWS_HELP,
    check_plan_source,
    check_views,
    exit_on_error,
    fail,
)
from seg2reg.service.errors import Seg2RegError
from seg2reg.service.files import write_atomically
from seg2reg.service.layout import Layout
from seg2reg.service.options import (
    DEFAULT_CAMERA_HEIGHT_M,
    DEFAULT_MIN_PLANE_AGREEMENT,
    DEFAULT_PLAN_SOURCE,
    DEFAULT_SIMPLIFY_M,
    LayoutOptions,
)
from seg2reg.service.predictor import LayoutPredictor
from seg2reg.service.schemas import LayoutResponse, ModelInfo


def register(app: typer.Typer) -> None:
    """Add the ``predict`` command to the root app."""
    app.command("predict")(predict)


def predict(
    images: Annotated[list[Path], typer.Argument(metavar="IMAGE...", help="Equirectangular panoramas (2:1).")],
    out: Annotated[Path, typer.Option("--out", "-o", help="JSON file (one image) or directory (several).")],
    model: Annotated[
        Optional[Path], typer.Option("--model", "-m", help="Seg2Reg ONNX model (default: the bundled one).")
    ] = None,
    camera_height: Annotated[
        float, typer.Option(help="Camera-to-floor distance, metres; sets the scale.")
    ] = DEFAULT_CAMERA_HEIGHT_M,
    secondary: Annotated[
        bool, typer.Option("--secondary/--no-secondary", help="Render secondary cameras (hidden walls).")
    ] = True,
    views: Annotated[int, typer.Option(help=VIEWS_HELP, callback=check_views)] = 1,
    plan_source: Annotated[str, typer.Option(help=PLAN_SOURCE_HELP, callback=check_plan_source)] = DEFAULT_PLAN_SOURCE,
    threads: Annotated[Optional[int], typer.Option(min=1, help="onnxruntime intra-op threads.")] = None,
    include_primary: Annotated[bool, typer.Option(help="Add the primary-camera polygon to the JSON.")] = False,
    simplify: Annotated[
        float, typer.Option(min=0.0, help="Floor-polygon simplification tolerance, metres (0: every vertex).")
    ] = DEFAULT_SIMPLIFY_M,
) -> None:
    """Write the room layout (floor polygon and height, metres) of each panorama as JSON."""
    with exit_on_error():
        options = LayoutOptions(
            camera_height_m=camera_height,
            secondary=secondary,
            simplify_m=simplify,
            plan_source=plan_source,
            test_time_views=views,
            include_primary=include_primary,
        )
    targets = _output_paths(images, out)
    with exit_on_error():
        predictor = LayoutPredictor(model, intra_op_threads=threads)
    model_info = ModelInfo.from_metadata(predictor.metadata)
    failures = 0
    for image, target in zip(images, targets):
        try:
            layout = predictor.predict(image, options)
            document = LayoutResponse.from_layout(layout, model_info, include_primary=options.include_primary)
            write_atomically(target, document.model_dump_json() + "\n")
        except Seg2RegError as exc:
            failures += _report_failure(image, exc.message)
            continue
        except OSError as exc:
            failures += _report_failure(image, f"cannot write {target}: {exc.strerror or exc}")
            continue
        typer.echo(
            f"{image} -> {target}: {document.num_corners} corners, {document.area_m2:.2f} m², "
            f"height {document.layout_height:.2f} m"
        )
        _warn_if_unreliable(image, layout)
    if failures:
        raise typer.Exit(EXIT_BAD_INPUT)


def _output_paths(images: list[Path], out: Path) -> list[Path]:
    """The JSON path of each image; raises ``typer.Exit`` on an ambiguous ``--out``."""
    if len(images) == 1:
        return [out / f"{images[0].stem}.json" if out.is_dir() else out]
    if out.exists() and not out.is_dir():
        raise fail(f"--out {out} must be a directory when predicting {len(images)} images")
    stems = [image.stem for image in images]
    duplicates = sorted({stem for stem in stems if stems.count(stem) > 1})
    if duplicates:
        raise fail(f"several images would write the same file in {out}: {', '.join(duplicates)}")
    return [out / f"{stem}.json" for stem in stems]


def _warn_if_unreliable(image: Path, layout: Layout) -> None:
    """A ``warning:`` line on stderr when the floor and ceiling reads of the room disagree."""
    if layout.plane_agreement < DEFAULT_MIN_PLANE_AGREEMENT:
        print(
            f"warning: {image}: the floor and ceiling lines disagree (plane agreement {layout.plane_agreement:.2f} "
            f"< {DEFAULT_MIN_PLANE_AGREEMENT}), so this layout is unreliable; is the panorama upright (level "
            "horizon) and of one room?",
            file=sys.stderr,
        )


def _report_failure(image: Path, message: str) -> int:
    """Print ``error: <image>: <message>`` on stderr; returns 1 (one more failure)."""
    prefix = f"{image}: "
    print(f"error: {message if message.startswith(prefix) else prefix + message}", file=sys.stderr)
    return 1
