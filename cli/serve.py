"""``seg2reg serve``: the REST service (``seg2reg.service.app``) under uvicorn.

The settings are the ``SEG2REG_*`` environment (``seg2reg.service.settings``) overridden by
the command's options. With one worker (the default) they are handed to ``create_app`` and
uvicorn runs that app object. Without ``--model``, the bundled model serves; an unusable model
still starts the service, which answers 503 (``seg2reg.service.app``). uvicorn runs
``seg2reg.service.connections``' protocol: a header-read timeout and a cap on open connections.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer
from pydantic import ValidationError

from seg2reg.cli.console import ALIGN_HELP, PLAN_SOURCE_HELP, VIEWS_HELP, Views, fail
from seg2reg.service.options import AlignMode, PlanSource
from seg2reg.service.settings import ENV_PREFIX, ServiceSettings

APP_FACTORY = "seg2reg.service.app:app_from_environment"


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
    import uvicorn

    from seg2reg.service.app import create_app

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
        settings = ServiceSettings(**overrides)
    except ValidationError as exc:
        raise fail(f"invalid {ENV_PREFIX}* environment: {exc}") from exc
    if review is not None and workers != 1:
        raise fail("--review needs --workers 1 (one process owns the folder's edits)")
    if workers == 1:
        app = create_app(settings)
        if review is not None:
            from seg2reg.service.review import add_review

            if not review.is_dir():
                raise fail(f"{review}: review folder not found")
            add_review(app, review)
        uvicorn.run(app, host=host, port=port, log_level=log_level, **_connection_limits(settings))
        return
    # uvicorn starts each extra worker as a fresh process that imports the app factory by name,
    # so an app object cannot be passed: the environment is the one channel those processes read.
    for name, value in overrides.items():
        os.environ[f"{ENV_PREFIX}{name.upper()}"] = str(value)
    from seg2reg.service.connections import PROTOCOL_PATH

    limits = {**_connection_limits(settings), "http": PROTOCOL_PATH}  # each worker reads the environment
    uvicorn.run(APP_FACTORY, factory=True, host=host, port=port, workers=workers, log_level=log_level, **limits)


def _connection_limits(settings: ServiceSettings) -> dict[str, object]:
    """uvicorn's options for the settings' header timeout, keep-alive and connection cap."""
    from seg2reg.service.connections import guarded_protocol

    return {"http": guarded_protocol(settings), "timeout_keep_alive": settings.keep_alive_s}
