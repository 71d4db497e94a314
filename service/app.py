"""The REST service: ``POST /layout`` and ``GET /healthz``, built by ``create_app(settings)``.

Run it with ``seg2reg serve`` or ``uvicorn --factory seg2reg.service.app:app_from_environment``.

Model loading (lifespan). The model named by ``settings.model_path`` (default: the bundled
model) is loaded once at start-up. If it is missing or invalid the service still starts, logs why, answers
``POST /layout`` with 503 ``model_not_ready`` (the message says why) and ``GET /healthz``
with 503 ``{"status": "model_not_ready", "message": ...}`` — so a container without a
usable model is reported unhealthy by Docker's ``HEALTHCHECK`` rather than crash-looping.

Routes live in ``seg2reg.service.api`` (an ``APIRouter`` with dependencies).

Errors. Every error body is ``{"error": {"code", "message"}}``: ``Seg2RegError`` subclasses
keep their code and get their HTTP status from ``HTTP_STATUS`` (422 bad image/parameter/no
layout, 413 too large, 503 no model); the errors themselves know nothing of HTTP. Request
validation → 422 ``invalid_request``; unknown route → 404 ``not_found``; wrong method →
405 ``method_not_allowed``; anything unexpected → 500 ``internal_error``.

Uploads. A request body above ``max_upload_bytes`` + a small allowance for the multipart
framing is refused with 413 as soon as its ``Content-Length`` (or, when streamed, the
bytes received so far) exceed it, before the rest is read. Decoding and inference run in
FastAPI's threadpool (the endpoint is synchronous): OpenCV and onnxruntime release the GIL.
"""

from __future__ import annotations

import logging
from contextlib import asynccontextmanager
from typing import AsyncIterator, Optional

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.datastructures import Headers
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from seg2reg.service import errors
from seg2reg.service.api import router
from seg2reg.service.predictor import LayoutPredictor
from seg2reg.service.schemas import ErrorResponse
from seg2reg.service.settings import ServiceSettings, get_settings

logger = logging.getLogger(__name__)

MULTIPART_OVERHEAD_BYTES = 64 * 1024
"""Allowance for multipart boundaries, part headers and the small form fields."""

_HTTP_ERROR_CODES = {400: "bad_request", 404: "not_found", 405: "method_not_allowed", 413: "payload_too_large"}

HTTP_STATUS: dict[type[errors.Seg2RegError], int] = {
    errors.InvalidImageError: 422,
    errors.InvalidParameterError: 422,
    errors.InvalidDensityError: 422,
    errors.NoValidLayoutError: 422,
    errors.ImageTooLargeError: 413,
    errors.ModelNotReadyError: 503,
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
        app.state.predictor, app.state.model_problem = _load_predictor(settings)
        yield

    app = FastAPI(title="seg2reg", summary="360° room layout from one panorama (Seg2Reg)", lifespan=lifespan)
    app.state.settings = settings
    app.state.predictor, app.state.model_problem = None, "the service has not started (lifespan not run)"
    app.add_middleware(_BodySizeLimit, max_body_bytes=settings.max_upload_bytes + MULTIPART_OVERHEAD_BYTES)
    _add_exception_handlers(app)
    app.include_router(router)
    return app


def app_from_environment() -> FastAPI:
    """Factory for ``uvicorn --factory``: ``create_app`` with settings from the environment."""
    return create_app(get_settings())


def _load_predictor(settings: ServiceSettings) -> tuple[Optional[LayoutPredictor], str]:
    """(predictor, "") or (None, why no model is available)."""
    try:
        predictor = LayoutPredictor(
            settings.model_path,
            intra_op_threads=settings.intra_op_threads,
            aspect_tolerance=settings.aspect_tolerance,
            max_pixels=settings.max_pixels,
            max_bytes=settings.max_upload_bytes,
        )
    except errors.Seg2RegError as exc:
        logger.error("model not loaded: %s", exc.message)
        return None, exc.message
    logger.info("loaded model %s from %s", predictor.metadata.name, predictor.model_path)
    return predictor, ""


def _error(status: int, code: str, message: str, headers: Optional[dict[str, str]] = None) -> JSONResponse:
    return JSONResponse(ErrorResponse.of(code, message).model_dump(), status_code=status, headers=headers)


def _add_exception_handlers(app: FastAPI) -> None:
    @app.exception_handler(errors.Seg2RegError)
    async def seg2reg_error(request: Request, exc: errors.Seg2RegError) -> JSONResponse:
        return _error(http_status(exc), exc.code, exc.message)

    @app.exception_handler(RequestValidationError)
    async def validation_error(request: Request, exc: RequestValidationError) -> JSONResponse:
        problems = "; ".join(
            f"{'.'.join(str(part) for part in error['loc'][1:]) or 'request'}: {error['msg']}" for error in exc.errors()
        )
        return _error(422, "invalid_request", problems)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        code = _HTTP_ERROR_CODES.get(exc.status_code, "http_error")
        return _error(exc.status_code, code, str(exc.detail), headers=exc.headers)

    @app.exception_handler(Exception)
    async def unexpected_error(request: Request, exc: Exception) -> JSONResponse:
        logger.exception("unexpected error on %s %s", request.method, request.url.path)
        return _error(500, "internal_error", "internal server error")


class _BodySizeLimit:
    """ASGI middleware: 413 once a request body exceeds ``max_body_bytes``.

    The declared ``Content-Length`` is checked before anything is read; a streamed body
    is counted chunk by chunk and refused as soon as it crosses the limit.
    """

    def __init__(self, app: ASGIApp, max_body_bytes: int) -> None:
        self.app = app
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = Headers(scope=scope).get("content-length", "")
        if declared.isdigit() and int(declared) > self.max_body_bytes:
            await _error(413, "payload_too_large", self._message(int(declared)))(scope, receive, send)
            return
        received = 0

        async def receive_with_limit() -> Message:
            nonlocal received
            message = await receive()
            received += len(message.get("body", b""))
            if received > self.max_body_bytes:
                raise StarletteHTTPException(413, detail=self._message(received))
            return message

        await self.app(scope, receive_with_limit, send)

    def _message(self, size: int) -> str:
        return f"request body of {size} bytes exceeds the limit of {self.max_body_bytes} bytes"
