"""``seg2reg serve``: the REST service (``seg2reg.service.app``) under uvicorn.

Options reach the app, and every worker process, through the ``SEG2REG_*`` environment
variables of ``seg2reg.service.settings``; ``--model`` and ``--threads`` set
``SEG2REG_MODEL_PATH`` and ``SEG2REG_INTRA_OP_THREADS``. Without either, the bundled model
serves; an unusable model still starts the service, which answers 503 (``seg2reg.service.app``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Annotated, Optional

import typer
from pydantic import ValidationError

from seg2reg.cli.console import PLAN_SOURCE_HELP, VIEWS_HELP, check_plan_source, check_views, fail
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
    workers: Annotated[int, typer.Option(min=1, help="Worker processes, each with its own model.")] = 1,
    threads: Annotated[Optional[int], typer.Option(min=1, help="onnxruntime intra-op threads per worker.")] = None,
    views: Annotated[
        Optional[int],
        typer.Option(help=f"{VIEWS_HELP} Else ${ENV_PREFIX}TEST_TIME_VIEWS, else 1.", callback=check_views),
    ] = None,
    plan_source: Annotated[
        Optional[str],
        typer.Option(help=f"{PLAN_SOURCE_HELP} Else ${ENV_PREFIX}PLAN_SOURCE, else ceiling.", callback=check_plan_source),
    ] = None,
    log_level: Annotated[str, typer.Option(help="uvicorn log level.")] = "info",
) -> None:
    """Serve POST /layout and GET /healthz over HTTP."""
    import uvicorn

    if model is not None:
        if not model.is_file():
            raise fail(f"{model}: model file not found")
        os.environ[f"{ENV_PREFIX}MODEL_PATH"] = str(model.resolve())
    if threads is not None:
        os.environ[f"{ENV_PREFIX}INTRA_OP_THREADS"] = str(threads)
    if views is not None:
        os.environ[f"{ENV_PREFIX}TEST_TIME_VIEWS"] = str(views)
    if plan_source is not None:
        os.environ[f"{ENV_PREFIX}PLAN_SOURCE"] = plan_source
    try:
        settings = ServiceSettings()
    except ValidationError as exc:
        raise fail(f"invalid {ENV_PREFIX}* environment: {exc}") from exc
    uvicorn.run(APP_FACTORY, factory=True, host=host, port=port, workers=workers, log_level=log_level)
