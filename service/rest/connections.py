"""uvicorn's HTTP protocol (httptools) with two limits it lacks: a header-read timeout and a
cap on open connections.

uvicorn bounds an idle keep-alive connection (``timeout_keep_alive``, armed after a response)
but nothing bounds a connection whose request line or headers never finish: a new connection
that sends nothing, or a few bytes of a request line, was held for as long as the client
liked (issue 35: 3000 such connections held ≥ 60 s). Its ``limit_concurrency`` answers 503 only
once a request's headers are complete, so it does not cap them either.

``GuardedHttpTools``:

* from the moment a connection opens, and from the first byte of each later request, the
  request's headers must be complete within ``header_timeout_s`` (``SEG2REG_HEADER_TIMEOUT_S``,
  10 s), else the connection gets 408 ``request_timeout`` and is closed; once the headers are in,
  the body's own deadline is ``BodyLimits``'. Between requests an idle connection is uvicorn's
  keep-alive (``SEG2REG_KEEP_ALIVE_S``), closed without an answer, however long it is set
  (a load balancer's idle timeout wants the backend's keep-alive longer than its own);
* a connection beyond ``max_connections`` open ones (``SEG2REG_MAX_CONNECTIONS``, 1000) gets
  503 ``overloaded`` with ``Retry-After: 1`` and is closed at once, before anything is read;
* a request answered before its body has arrived (a 401, 413 or 503 from the headers) has the rest
  of its body drained within the limits an admitted body has, ``body_timeout_s``
  (``SEG2REG_BODY_TIMEOUT_S``, 30 s) and the largest body (``max_body_bytes``): a client that sends
  it within those reads its answer and keeps its connection, one that goes on is cut off without
  a second answer. uvicorn read and discarded such a body for as long as it came (a
  client streaming after its 401 cost the server 7.6 CPU-seconds a connection, then got a bogus
  408 from the header timer); closing at once instead would reset the connection under a client
  still sending, which then never reads its answer.

``guarded_protocol(settings)`` gives the class with a server's settings (``seg2reg serve``);
``GuardedHttpTools`` itself, which uvicorn's worker processes import by name, reads them from the
``SEG2REG_*`` environment.
"""

from __future__ import annotations

import asyncio
import json
from typing import Any, ClassVar, Optional

from uvicorn.protocols.http.httptools_impl import HttpToolsProtocol

from seg2reg.service.rest.settings import ServiceSettings, get_settings

PROTOCOL_PATH = "seg2reg.service.rest.connections:GuardedHttpTools"
"""What ``uvicorn.run(http=...)`` imports in each worker process."""


def _response(status: str, code: str, message: str, extra: str = "") -> bytes:
    body = json.dumps({"error": {"code": code, "message": message}}).encode()
    head = (
        f"HTTP/1.1 {status}\r\ncontent-type: application/json\r\ncontent-length: {len(body)}\r\n"
        f"{extra}connection: close\r\n\r\n"
    )
    return head.encode("latin-1") + body


class GuardedHttpTools(HttpToolsProtocol):
    """``HttpToolsProtocol`` plus the header timeout and the connection cap (module docstring)."""

    header_timeout_s: ClassVar[Optional[float]] = None
    max_connections: ClassVar[Optional[int]] = None
    max_body_bytes: ClassVar[Optional[int]] = None
    body_timeout_s: ClassVar[Optional[float]] = None

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if type(self).header_timeout_s is None or type(self).max_connections is None:
            settings = get_settings()
            type(self).header_timeout_s = settings.header_timeout_s
            type(self).max_connections = settings.max_connections
            type(self).max_body_bytes = settings.max_body_bytes
            type(self).body_timeout_s = settings.body_timeout_s
        self._header_timer: Optional[asyncio.TimerHandle] = None
        self._between_requests = False
        self._body_pending = False
        self._drain_left: Optional[int] = None  # bytes of an answered request's body still accepted
        self._drain_timer: Optional[asyncio.TimerHandle] = None

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        if len(self.connections) > (self.max_connections or 0):
            message = f"the server holds its limit of {self.max_connections} open connections; retry in 1 s"
            transport.write(_response("503 Service Unavailable", "overloaded", message, "retry-after: 1\r\n"))
            transport.close()
            return
        self._arm_header_timer()

    def connection_lost(self, exc: Optional[Exception]) -> None:
        self._cancel_header_timer()
        self._stop_draining()
        super().connection_lost(exc)

    def on_headers_complete(self) -> None:
        self._cancel_header_timer()
        self._body_pending = True
        super().on_headers_complete()

    def on_message_complete(self) -> None:
        self._body_pending = False
        super().on_message_complete()
        if self._drain_left is not None:  # the answered request's body is all in: the connection is kept
            self._stop_draining()
            self._between_requests = True
            keep_alive = self.loop.call_later(self.timeout_keep_alive, self.timeout_keep_alive_handler)
            self.timeout_keep_alive_task = keep_alive

    def on_response_complete(self) -> None:
        super().on_response_complete()
        if self.transport.is_closing():
            return
        if self._body_pending:  # answered before its body arrived: drain the rest, within bounds
            self._drain_left = self.max_body_bytes or 0
            self._drain_timer = self.loop.call_later(self.body_timeout_s or 0.0, self.transport.close)
        else:
            self._between_requests = True  # idle until the next request's first byte: keep-alive's time

    def data_received(self, data: bytes) -> None:
        if self._drain_left is not None:
            self._drain_left -= len(data)
            if self._drain_left < 0:
                self.transport.close()
                return
        elif self._between_requests and not self.transport.is_closing():
            self._between_requests = False
            self._arm_header_timer()
        super().data_received(data)

    def _stop_draining(self) -> None:
        if self._drain_timer is not None:
            self._drain_timer.cancel()
            self._drain_timer = None
        self._drain_left = None

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        self._header_timer = self.loop.call_later(self.header_timeout_s or 0.0, self._headers_too_slow)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _headers_too_slow(self) -> None:
        self._header_timer = None
        if self.transport.is_closing():
            return
        if self.cycle is not None and not self.cycle.response_complete:
            return  # a request is being answered: pipelined bytes wait for it
        message = f"the request's headers did not arrive within {self.header_timeout_s:g} s"
        self.transport.write(_response("408 Request Timeout", "request_timeout", message))
        self.transport.close()


def guarded_protocol(settings: ServiceSettings) -> type[GuardedHttpTools]:
    """``GuardedHttpTools`` with ``settings``' header timeout and connection cap."""
    return type(
        "GuardedHttpTools",
        (GuardedHttpTools,),
        {
            "header_timeout_s": settings.header_timeout_s,
            "max_connections": settings.max_connections,
            "max_body_bytes": settings.max_body_bytes,
            "body_timeout_s": settings.body_timeout_s,
        },
    )
