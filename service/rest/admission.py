"""Admission control of the REST service: bounded concurrency, a bounded queue, a memory budget.

Every ``POST /layout`` asks ``Admission.slot(cost_bytes)`` for a place before anything heavy
happens. The request is refused at once with ``OverloadedError`` (503 ``overloaded`` with
``Retry-After``) when

* ``max_concurrent`` inferences run and ``max_queue`` requests already wait, or
* the decoded bytes of the admitted requests plus its own would pass ``memory_budget_bytes``.

An admitted request waits for one of the ``max_concurrent`` inference threads; a request that
has not started within ``queue_timeout_s`` is refused the same way.

**The queue shortens under overload.** A refusal means requests arrive faster than they are
served; a long queue then only makes every admitted request wait longer (and the clients behind
a full queue are refused anyway). So for ``overload_window_s`` after a refusal of a request that
not even the full queue had a place for (or one that waited out ``queue_timeout_s``, or
passed the memory budget) the queue holds ``overload_queue`` places instead of ``max_queue``.
The refusals the short queue itself causes do not prolong it: after a burst the full queue comes
back, so load that the service keeps up with, such as clients that wait for each answer, keeps
the full queue for its bursts; sustained overload fills the full queue again within moments and
shortens it again, which bounds an admitted request's wait to about
``overload_queue / max_concurrent`` inference times (``bench/bench_service.py`` overload). When
the queue shortens, the requests that joined it last and still wait beyond its new length are
refused too (they would wait longest; nothing has run for them). CoDel-style load shedding:
the queue's length follows whether it drains, not a fixed depth. The checks run on the event
loop, so a refusal costs no thread and no decoding.

A request holds its place from its headers: ``middleware.LoadShedding`` counts the requests
whose bodies are still arriving (``arriving``) with the admitted ones and refuses ``POST /layout``
before reading its body when they fill every place (``crowded()``), so that a flood of refused
requests costs the admitted ones as little CPU as possible, and at most
``max_concurrent + max_queue`` upload bodies are held in memory at once.

The decoded size of a request is known before decoding, from the image header
(``image_io.decoded_bytes``), so the service's peak memory is about the model and its sessions,
plus ``memory_budget_bytes`` of decoded images, plus the bodies of the requests with a place
(each at most the upload cap).
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Optional, TypeVar

import anyio
import anyio.to_thread

from seg2reg.service.core.errors import OverloadedError

T = TypeVar("T")


class Admission:
    """Shared by the requests of one app (``app.state.admission``).

    Args:
        max_concurrent: inferences run at once (threads of the limiter).
        max_queue: admitted requests that may wait for an inference thread.
        memory_budget_bytes: decoded image bytes the admitted requests may hold together.
        queue_timeout_s: longest wait for an inference thread, seconds.
        overload_queue: queue places for ``overload_window_s`` after a refusal (at most, and by
            default, ``max_queue``).
        overload_window_s: how long a refusal keeps the queue short, seconds.
        retry_after_s: the ``Retry-After`` a refusal suggests, seconds.
        clock: monotonic seconds (a test may pass its own).
    """

    def __init__(
        self,
        max_concurrent: int,
        max_queue: int,
        memory_budget_bytes: int,
        queue_timeout_s: float,
        overload_queue: Optional[int] = None,
        overload_window_s: float = 2.0,
        retry_after_s: int = 1,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.max_concurrent, self.max_queue = max_concurrent, max_queue
        self.overload_queue = max_queue if overload_queue is None else min(overload_queue, max_queue)
        self.overload_window_s = overload_window_s
        self.memory_budget_bytes, self.queue_timeout_s = memory_budget_bytes, queue_timeout_s
        self.retry_after_s = retry_after_s
        self.limiter = anyio.CapacityLimiter(max_concurrent)
        self.admitted = 0
        self.arriving = 0
        self.bytes_in_flight = 0
        self._clock = clock
        self._last_refusal = -math.inf
        self._waiting: dict[int, anyio.CancelScope] = {}  # requests waiting for a thread, oldest first
        self._tickets = itertools.count()

    def queue_limit(self) -> int:
        """Queue places now: ``overload_queue`` within ``overload_window_s`` of a refusal, else ``max_queue``."""
        overloaded = self._clock() - self._last_refusal < self.overload_window_s
        return self.overload_queue if overloaded else self.max_queue

    def full(self) -> bool:
        """Whether a request would be refused now for want of a running or queued place."""
        return self.admitted >= self.max_concurrent + self.queue_limit()

    def crowded(self) -> bool:
        """Whether a request arriving now finds every place held, by the admitted requests or by
        those whose bodies are still arriving (``arriving``, kept by ``middleware.LoadShedding``)."""
        return self._held() >= self.max_concurrent + self.queue_limit()

    def _held(self) -> int:
        """Places held: by the admitted requests, or by those still arriving (which include them)."""
        return max(self.admitted, self.arriving)

    def refusal(self) -> OverloadedError:
        """The error a request refused for want of a place gets; the queue shortens when not even
        the full queue had a place for it."""
        return self._refuse(
            f"{self.max_concurrent} running and {self.queue_limit()} queued",
            shorten=self._held() >= self.max_concurrent + self.max_queue,
        )

    def _refuse(self, why: str, shorten: bool = True) -> OverloadedError:
        if shorten:
            self._last_refusal = self._clock()
            for scope in list(self._waiting.values())[self.overload_queue :]:
                scope.cancel()  # the newest waiters beyond the short queue
        return OverloadedError(
            f"the service is overloaded ({why}); retry in {self.retry_after_s} s", self.retry_after_s
        )

    @asynccontextmanager
    async def slot(self, cost_bytes: int) -> AsyncIterator[None]:
        """Hold a place for one request that decodes ``cost_bytes``; raises ``OverloadedError``."""
        if self.full():
            raise self.refusal()
        if cost_bytes > self.memory_budget_bytes:
            raise self._refuse(f"the image needs {cost_bytes} bytes, more than the whole budget")
        if self.bytes_in_flight + cost_bytes > self.memory_budget_bytes:
            raise self._refuse(f"decoding budget of {self.memory_budget_bytes} bytes in use")
        self.admitted += 1
        self.bytes_in_flight += cost_bytes
        try:
            yield
        finally:
            self.admitted -= 1
            self.bytes_in_flight -= cost_bytes

    async def run(self, function: Callable[..., T], *args: object) -> T:
        """``function(*args)`` on an inference thread, once one is free within ``queue_timeout_s``;
        ``OverloadedError`` when none is, or when the queue shortens with this request beyond it."""
        ticket, scope = next(self._tickets), anyio.CancelScope()
        self._waiting[ticket] = scope
        try:
            with scope, anyio.fail_after(self.queue_timeout_s):
                await self.limiter.acquire()
        except TimeoutError as exc:
            raise self._refuse(f"no inference thread free within {self.queue_timeout_s:g} s") from exc
        finally:
            del self._waiting[ticket]
        if scope.cancelled_caught:
            raise self._refuse("the queue shortened under overload", shorten=False)
        try:
            return await anyio.to_thread.run_sync(function, *args, limiter=_UNLIMITED)
        finally:
            self.limiter.release()


_UNLIMITED = anyio.CapacityLimiter(math.inf)
"""The threads themselves are bounded by ``Admission.limiter``; this one only avoids anyio's default 40."""
