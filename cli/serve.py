"""``seg2reg serve``: the REST service under uvicorn (``seg2reg.service.rest.server``).

The settings are the ``SEG2REG_*`` environment (``seg2reg.service.rest.settings``) overridden by
the command's options, checked here so that a bad value is a CLI error. Without ``--model``, the
bundled model serves; an unusable model still starts the service, which answers 503
(``seg2reg.service.rest.app``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Optional

import typer
from pydantic import ValidationError
from pydantic_settings import SettingsError

from seg2reg.cli.console import ALIGN_HELP, PLAN_SOURCE_HELP, VIEWS_HELP, Views, fail
from seg2reg.service.core.options import AlignMode, PlanSource
from seg2reg.service.rest.settings import ENV_PREFIX, ServiceSettings


def register(app: typer.Typer) -> None:
    """Add the ``serve`` command to the root app."""
    app.command("serve")(serve)


def serve(
    host: Annotated[str, typer.Option(help="Interface to bind (0.0.0.0 for all).")] = "127.0.0.1",
    port: Annotated[int, typer.Option(min=0, max=65535, help="TCP port.")] = 8000,
    model: Annotated[
        Optional[Path],
        typer.Option("--model", "-m", help=f"Seg2Reg ONNX model (else ${ENV_PREFIX}MODEL_PATH, else the bundled one)."),
    ] = None,
    workers: Annotated[
        int,
        typer.Option(
            min=1,
            help="uvicorn server processes, each with its own queue and inference processes "
            f"(${ENV_PREFIX}INFERENCE); one already uses every core.",
        ),
    ] = 1,
    threads: Annotated[Optional[int], typer.Option(min=1, help="onnxruntime intra-op threads per inference.")] = None,
    views: Annotated[
        Optional[Views], typer.Option(help=f"{VIEWS_HELP} Else ${ENV_PREFIX}TEST_TIME_VIEWS, else 1.")
    ] = None,
    plan_source: Annotated[
        Optional[PlanSource], typer.Option(help=f"{PLAN_SOURCE_HELP} Else ${ENV_PREFIX}PLAN_SOURCE, else ceiling.")
    ] = None,
    align: Annotated[
        Optional[AlignMode], typer.Option(help=f"{ALIGN_HELP} Else ${ENV_PREFIX}ALIGN, else auto.")
    ] = None,
    log_level: Annotated[str, typer.Option(help="uvicorn log level.")] = "info",
    review: Annotated[
        Optional[Path],
        typer.Option(
            help="Serve this folder's panoramas and the layouts predict --out-dir wrote beside them as a review "
            "queue at /review (least confident first); saving an edit writes <stem>.edited.json beside the image."
        ),
    ] = None,
) -> None:
    """Serve the layout service over HTTP: POST /layout (a panorama in, its layout out), GET /healthz (liveness),
    GET /readyz (200 once the model is warm), the web page at GET /, the API docs at GET /docs
    (schema: GET /openapi.json)."""
    from seg2reg.service.rest.server import run_server

    if model is not None and not model.is_file():
        raise fail(f"{model}: model file not found")
    overrides = {
        "model_path": None if model is None else model.resolve(),
        "intra_op_threads": threads,
        "test_time_views": views,
        "plan_source": plan_source,
        "align": align,
    }
    overrides = {name: value for name, value in overrides.items() if value is not None}
    try:
        ServiceSettings(**overrides)
    except ValidationError as exc:
        raise fail(f"invalid {ENV_PREFIX}* environment: {exc}") from exc
    except SettingsError as exc:  # a value pydantic-settings cannot even parse (a list that is not JSON)
        example = f"""{ENV_PREFIX}CORS_ORIGINS='["https://example.com"]'"""
        raise fail(f"invalid {ENV_PREFIX}* environment: {exc} ({_cause(exc)}); a list is JSON: {example}") from exc
    if review is not None and workers != 1:
        raise fail("--review needs --workers 1 (one process owns the folder's edits)")
    if review is not None and not review.is_dir():
        raise fail(f"{review}: review folder not found")
    run_server(overrides, host=host, port=port, workers=workers, log_level=log_level, review=review)


def _cause(exc: BaseException) -> str:
    """The innermost reason behind ``exc`` (pydantic-settings wraps the JSON parser's error)."""
    while exc.__cause__ is not None:
        exc = exc.__cause__
    return str(exc)
