"""The REST service, built by ``create_app(settings)``: routes in ``seg2reg.service.rest.api``.

Run it with ``seg2reg serve`` or ``uvicorn --factory seg2reg.service.rest.app:app_from_environment``.

Start-up (lifespan). The model named by ``settings.model_path`` (default: the bundled model) is
loaded once, with ``settings.threads_per_inference`` onnxruntime threads, and runs one warm-up
inference (``seg2reg.service.rest.health``). With ``settings.inference == "processes"`` (the default)
``settings.concurrency`` worker processes then load it too and run their own warm-up
(``seg2reg.service.rest.workers``); requests run there, and the parent's copy gives the model's
metadata and image limits. If it cannot be loaded or fails its warm-up, the service
still starts: ``GET /healthz`` (liveness) answers 200, ``GET /readyz`` (readiness, what Docker's
``HEALTHCHECK`` asks) and ``POST /layout`` answer 503 ``model_not_ready``.

Errors. Every error body is ``{"error": {"code", "message"}}``: ``Seg2RegError`` subclasses keep
their code and get their HTTP status from ``HTTP_STATUS`` (422 bad image/parameter/no layout,
413 too large, 401 no API key, 503 no model or overloaded, the latter with ``Retry-After``);
the errors themselves know nothing of HTTP. Request validation → 422 ``invalid_request``;
unknown route → 404 ``not_found``; wrong method → 405 ``method_not_allowed``; a body too slow
to arrive → 408 ``request_timeout``; a body that is not multipart → 400 ``invalid_multipart``;
each in our own words (``seg2reg.service.rest.request_errors``). A 5xx never shows a path or a library's message: its
message names the request id (``X-Request-ID``), under which the server log has the details.

Load (``seg2reg.service.rest.admission``). At most ``settings.concurrency`` inferences run at once
and ``settings.queue_length`` wait (``settings.overload_queue_length`` while refusals go on);
the decoded images of admitted requests stay within ``settings.memory_budget_bytes``; beyond
either, 503 ``overloaded`` at once.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from functools import partial
from typing import Optional

import anyio.to_thread
import cv2
from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from seg2reg.service.core import errors
from seg2reg.service.core.options import LayoutOptions
from seg2reg.service.rest.admission import Admission
from seg2reg.service.rest.api import router
from seg2reg.service.rest.edit_routes import router as edit_router
from seg2reg.service.rest.health import NOT_LOADED, ModelHealth, probe_panorama, recover, warm_up
from seg2reg.service.rest.middleware import ApiKey, BodyLimits, LoadShedding, RequestId
from seg2reg.service.rest.negotiation import choose_output
from seg2reg.service.rest.pages import add_pages
from seg2reg.service.rest.request_errors import http_error as http_error_answer
from seg2reg.service.rest.request_errors import validation_message
from seg2reg.service.rest.schemas import ErrorResponse
from seg2reg.service.rest.settings import MULTIPART_OVERHEAD_BYTES, ServiceSettings, get_settings
from seg2reg.service.rest.workers import WorkerConfig, WorkerPool, compute_answer
from seg2reg.service.runtime.blas import limit_blas_threads
from seg2reg.service.runtime.predictor import LayoutPredictor

logger = logging.getLogger(__name__)

HTTP_STATUS: dict[type[errors.Seg2RegError], int] = {
    errors.InvalidImageError: 422,
    errors.InvalidParameterError: 422,
    errors.InvalidDensityError: 422,
    errors.NoValidLayoutError: 422,
    errors.ImageTooLargeError: 413,
    errors.UnauthorizedError: 401,
    errors.NotAcceptableError: 406,
    errors.MissingDependencyError: 501,
    errors.ModelNotReadyError: 503,
    errors.OverloadedError: 503,
    errors.InvalidModelError: 500,
}
"""The HTTP status of each error class; a subclass takes its nearest listed ancestor's, others 500."""


def http_status(error: errors.Seg2RegError) -> int:
    """The status ``error`` is answered with (``HTTP_STATUS`` along its class hierarchy)."""
    for cls in type(error).__mro__:
        if cls in HTTP_STATUS:
            return HTTP_STATUS[cls]
    return 500


def create_app(settings: Optional[ServiceSettings] = None) -> FastAPI:
    """Build the service; nothing is loaded until the app's lifespan starts.

    Args:
        settings: configuration; ``None`` reads ``SEG2REG_*`` via ``get_settings()``.
    """
    settings = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        cv2.setNumThreads(settings.threads_per_inference)  # OpenCV's pool, too, within one core per inference
        limit_blas_threads()  # and NumPy's BLAS, whose idle threads would spin (service/runtime/blas.py)
        app.state.predictor = _load_predictor(settings, app.state.health)
        if app.state.predictor is not None:
            warm_up(app.state.predictor, app.state.health)
        if app.state.health.ready and settings.inference == "processes":
            app.state.workers = WorkerPool(_worker_config(settings), settings.concurrency)
            await anyio.to_thread.run_sync(app.state.workers.warm_up, app.state.health)
        recovery = asyncio.get_running_loop().create_task(recover(app.state.health, partial(_probe, app)))
        try:
            yield
        finally:
            recovery.cancel()
            if app.state.workers is not None:
                await anyio.to_thread.run_sync(app.state.workers.close)
                app.state.workers = None

    app = FastAPI(
        title="seg2reg",
        summary="360° room layout from one panorama (Seg2Reg)",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.predictor = None
    app.state.workers = None
    app.state.health = ModelHealth(settings.ready_after_failures, settings.ready_probe_s)
    app.state.health.not_ready("the service has not started")
    app.state.admission = Admission(
        settings.concurrency,
        settings.queue_length,
        settings.memory_budget_bytes,
        settings.queue_timeout_s,
        overload_queue=settings.overload_queue_length,
        overload_window_s=settings.overload_window_s,
    )
    app.add_middleware(LoadShedding, admission=app.state.admission, path="/layout")
    app.add_middleware(
        BodyLimits,
        max_body_bytes=settings.max_body_bytes,
        timeout_s=settings.body_timeout_s,
        allowance=f"an image of at most {settings.max_upload_bytes} bytes, {MULTIPART_OVERHEAD_BYTES} for the form",
    )
    if settings.api_key is not None:  # outside the body's limits and the load shedding: auth comes first
        app.add_middleware(ApiKey, key=settings.api_key.get_secret_value())
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST"],
            allow_headers=["X-API-Key", "X-Request-ID"],
            expose_headers=["X-Request-ID"],
        )
    app.add_middleware(RequestId)
    _add_exception_handlers(app)
    app.include_router(router)
    app.include_router(edit_router)  # POST /layout/export: an edited layout's files
    add_pages(app)
    return app


def app_from_environment() -> FastAPI:
    """Factory for ``uvicorn --factory``: ``create_app`` with settings from the environment."""
    return create_app(get_settings())


def _load_predictor(settings: ServiceSettings, health: ModelHealth) -> Optional[LayoutPredictor]:
    """The predictor, or None (``health`` says the model could not be loaded; the log says why)."""
    try:
        predictor = _worker_config(settings).load_predictor()
    except errors.Seg2RegError as exc:
        logger.error("model not loaded: %s", exc.message)
        health.not_ready(NOT_LOADED)
        return None
    logger.info("loaded model %s from %s", predictor.metadata.name, predictor.model_path)
    return predictor


async def _probe(app: FastAPI) -> None:
    """One inference of the warm-up panorama by the path a request takes (``health.recover``)."""
    predictor: Optional[LayoutPredictor] = app.state.predictor
    if predictor is None:
        raise errors.ModelNotReadyError("no model is loaded")
    png = cv2.imencode(".png", probe_panorama(*predictor.input_size))[1]
    data, options, output = png.tobytes(), LayoutOptions(), choose_output(None, "json")
    workers: Optional[WorkerPool] = app.state.workers
    if workers is not None:
        await app.state.admission.run(workers.answer, data, options, output)
    else:
        await app.state.admission.run(compute_answer, predictor, data, options, output)


def _worker_config(settings: ServiceSettings) -> WorkerConfig:
    """How the parent and each worker load the model: the settings' path, threads and image limits."""
    return WorkerConfig(
        model_path=settings.model_path,
        intra_op_threads=settings.threads_per_inference,
        aspect_tolerance=settings.aspect_tolerance,
        max_pixels=settings.max_pixels,
        max_bytes=settings.max_upload_bytes,
        image_formats=settings.image_formats,
    )


def _request_id(request: Request) -> str:
    return getattr(request.state, "request_id", "-")


def _error(status: int, code: str, message: str, headers: Optional[dict[str, str]] = None) -> JSONResponse:
    return JSONResponse(ErrorResponse.of(code, message).model_dump(), status_code=status, headers=headers)


def _server_side(request: Request, what: str) -> str:
    return f"{what}; the server log has the details under request id {_request_id(request)}"


def _add_exception_handlers(app: FastAPI) -> None:
    @app.exception_handler(errors.Seg2RegError)
    async def seg2reg_error(request: Request, exc: errors.Seg2RegError) -> JSONResponse:
        status = http_status(exc)
        headers = {"Retry-After": str(exc.retry_after_s)} if isinstance(exc, errors.OverloadedError) else None
        passed_on = (errors.OverloadedError, errors.ModelNotReadyError, errors.MissingDependencyError)
        if status < 500 or isinstance(exc, passed_on):
            return _error(status, exc.code, exc.message, headers)
        logger.error("request %s: %s: %s", _request_id(request), exc.code, exc.message)
        return _error(status, exc.code, _server_side(request, "the model failed on this request"))

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, "invalid_request", validation_message(exc.errors()))

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code, message = http_error_answer(exc.status_code, exc.detail, request.method, request.url.path)
        return _error(exc.status_code, code, message, headers=exc.headers)

    @app.exception_handler(Exception)
    async def unexpected_error(request: Request, exc: Exception) -> JSONResponse:
        logger.exception(
            "request %s: unexpected error on %s %s", _request_id(request), request.method, request.url.path
        )
        return _error(500, "internal_error", _server_side(request, "internal server error"))
