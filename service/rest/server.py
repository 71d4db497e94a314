"""The app under uvicorn: one process serving the app object, or several from the app factory.

With one process the settings are handed to ``create_app`` and uvicorn runs that app object. With
more, uvicorn starts each as a fresh process that imports ``APP_FACTORY`` by name, so an app object
cannot be passed: the environment is the one channel those processes read, and the overrides are
written to it. uvicorn runs ``connections``' protocol either way: a header-read timeout and a cap
on open connections.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Optional

import uvicorn

from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.connections import PROTOCOL_PATH, guarded_protocol
from seg2reg.service.rest.review import add_review
from seg2reg.service.rest.settings import ENV_PREFIX, ServiceSettings

APP_FACTORY = "seg2reg.service.rest.app:app_from_environment"


def run_server(
    overrides: dict[str, Any],
    *,
    host: str,
    port: int,
    workers: int = 1,
    log_level: str = "info",
    review: Optional[Path] = None,
) -> None:
    """Serve until stopped. ``overrides``: ``ServiceSettings`` fields over the ``SEG2REG_*`` environment
    (already validated by the caller); ``review``: a folder served at ``/review`` (one process only)."""
    settings = ServiceSettings(**overrides)
    limits = {
        "http": guarded_protocol(settings),
        "timeout_keep_alive": settings.keep_alive_s,
        "timeout_graceful_shutdown": settings.shutdown_timeout_s,
    }
    if workers == 1:
        app = create_app(settings)
        if review is not None:
            add_review(app, review)
        uvicorn.run(app, host=host, port=port, log_level=log_level, **limits)
        return
    for name, value in overrides.items():
        os.environ[f"{ENV_PREFIX}{name.upper()}"] = str(value)
    limits["http"] = PROTOCOL_PATH  # each worker builds the protocol from the environment
    uvicorn.run(APP_FACTORY, factory=True, host=host, port=port, workers=workers, log_level=log_level, **limits)
