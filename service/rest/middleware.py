"""ASGI middleware of the REST service: request ids, and limits on the request body's size and time.

* ``RequestId``: every response carries ``X-Request-ID``: the client's own when it sent a usable
  one (1–64 characters of letters, digits, ``-``, ``_``, ``.``), else a fresh one. Handlers read it
  from ``request.state.request_id`` and name it in their log lines, so that a client quoting it
  finds the server-side details of its failure.
* ``BodyLimits``: 413 once a request body exceeds ``max_body_bytes``, 408 when it has not arrived
  within ``timeout_s``. The declared ``Content-Length`` is checked before anything is read; a
  streamed body is counted chunk by chunk and refused as soon as it crosses the limit; a client
  that stalls is cut off at the deadline instead of holding a connection and a buffer forever.
  What becomes of a body an early answer leaves unread is the connection's business
  (``connections``: it is drained within bounds, then the connection is closed).
* ``ApiKey``: with an API key configured, a ``POST`` without the key in ``X-API-Key`` gets 401
  ``unauthorized`` from its headers alone, before a byte of its body is read: an unauthenticated
  upload costs no disk, no parse and no wait for its body. The comparison is constant-time.
* ``LoadShedding``: while every place of admission is held, by admitted requests or by those whose
  bodies are still arriving (``Admission.crowded``), ``POST`` to its path gets 503 ``overloaded``
  with ``Retry-After`` before a byte of its body is read or parsed; a request let through counts
  as arriving until it is answered (``Admission.arriving``), so uploads are not read into memory
  beyond the places there are.
"""

from __future__ import annotations

import hmac
import re
import time
import uuid
from dataclasses import dataclass
from typing import Optional

import anyio
from fastapi.responses import JSONResponse
from starlette.datastructures import Headers, MutableHeaders
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from seg2reg.service.rest.admission import Admission
from seg2reg.service.rest.schemas import ErrorResponse

REQUEST_ID_HEADER = "X-Request-ID"
_USABLE_ID = re.compile(r"^[A-Za-z0-9._-]{1,64}$")


@dataclass
class RequestId:
    """Give every HTTP request an id (``scope["state"]["request_id"]``) and echo it in the response."""

    app: ASGIApp

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        offered = Headers(scope=scope).get(REQUEST_ID_HEADER, "")
        request_id = offered if _USABLE_ID.match(offered) else uuid.uuid4().hex
        scope.setdefault("state", {})["request_id"] = request_id

        async def send_with_id(message: Message) -> None:
            if message["type"] == "http.response.start":
                MutableHeaders(scope=message)[REQUEST_ID_HEADER] = request_id
            await send(message)

        await self.app(scope, receive, send_with_id)


@dataclass
class BodyLimits:
    """413 above ``max_body_bytes``; 408 when the body takes longer than ``timeout_s`` to arrive.

    ``allowance`` says in the 413's message what the limit is made of (the upload cap and the form
    around it), so that a client is not left to reconcile it with the documented upload cap.
    """

    app: ASGIApp
    max_body_bytes: int
    timeout_s: float
    allowance: str = ""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = Headers(scope=scope).get("content-length", "")
        if declared.isdigit() and int(declared) > self.max_body_bytes:
            await _refuse(scope, receive, send, 413, "payload_too_large", self._message(int(declared)))
            return
        received = 0
        deadline = time.monotonic() + self.timeout_s

        async def receive_with_limits() -> Message:
            nonlocal received
            try:
                with anyio.fail_after(max(deadline - time.monotonic(), 0.0)):
                    message = await receive()
            except TimeoutError as exc:
                raise StarletteHTTPException(
                    408, detail=f"the request body did not arrive within {self.timeout_s:g} s"
                ) from exc
            received += len(message.get("body", b""))
            if received > self.max_body_bytes:
                raise StarletteHTTPException(413, detail=self._message(received))
            return message

        await self.app(scope, receive_with_limits, send)

    def _message(self, size: int) -> str:
        made_of = f" ({self.allowance})" if self.allowance else ""
        return f"request body of {size} bytes exceeds the limit of {self.max_body_bytes} bytes{made_of}"


@dataclass
class ApiKey:
    """401 ``unauthorized`` for a ``POST`` whose ``X-API-Key`` header is not ``key``, from the headers."""

    app: ASGIApp
    key: str

    def __post_init__(self) -> None:
        if not self.key:
            raise ValueError("an empty API key would match an empty header")

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if _is_post(scope):
            offered = Headers(scope=scope).get("x-api-key", "").encode("latin-1")
            if not hmac.compare_digest(offered, self.key.encode()):
                await _refuse(scope, receive, send, 401, "unauthorized", "a valid X-API-Key header is required")
                return
        await self.app(scope, receive, send)


@dataclass
class LoadShedding:
    """503 ``overloaded`` for ``POST path`` while ``admission`` has no running or queued place left
    (``Admission.crowded``); the requests let through are ``Admission.arriving`` until answered."""

    app: ASGIApp
    admission: Admission
    path: str

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if not (_is_post(scope) and scope["path"] == self.path):
            await self.app(scope, receive, send)
            return
        if self.admission.crowded():
            refusal = self.admission.refusal()
            headers = {"Retry-After": str(refusal.retry_after_s)}
            await _refuse(scope, receive, send, 503, refusal.code, refusal.message, headers)
            return
        self.admission.arriving += 1
        try:
            await self.app(scope, receive, send)
        finally:
            self.admission.arriving -= 1


def _is_post(scope: Scope) -> bool:
    return scope["type"] == "http" and scope["method"] == "POST"


async def _refuse(
    scope: Scope, receive: Receive, send: Send, status: int, code: str, message: str, headers: Optional[dict] = None
) -> None:
    """Answer with the service's JSON error body (``ErrorResponse``) without reading the request body."""
    body = ErrorResponse.of(code, message).model_dump()
    await JSONResponse(body, status_code=status, headers=headers)(scope, receive, send)
