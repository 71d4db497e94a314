"""One inference per upload: ``POST /layout`` answers keyed by (image SHA-256, options, model).

The web page asks for the JSON, the overlay PNG and the plan SVG of one upload; an API client may
ask for the PNG after the JSON. Each such request would run the network again. ``ResultCache``
keeps the ``Layout`` of the last ``RESULT_CACHE_ENTRIES`` uploads for ``RESULT_CACHE_TTL_S``
seconds (least recently used first out; a layout is ~40 KB, so the cache stays near 1 MB), and a
request whose layout is being computed waits for that computation instead of starting another:
three formats of one upload, sent together or one after the other, run the network once. The
formats other than the one computed are rendered from the cached layout.

The cache lives on the event loop (``post_layout`` awaits it; nothing else touches it), so it
needs no lock. A failed computation is not kept: its waiters get its error, the next request
computes afresh.
"""

from __future__ import annotations

import asyncio
import hashlib
import time
from collections import OrderedDict
from collections.abc import Awaitable, Callable, Hashable
from typing import Any, Optional

from seg2reg.service.core.layout import Layout
from seg2reg.service.core.options import LayoutOptions

RESULT_CACHE_ENTRIES = 32
"""Uploads whose layouts are kept."""

RESULT_CACHE_TTL_S = 300.0
"""Seconds a layout is kept after it was computed."""

Answer = tuple[Layout, Optional[bytes]]
"""A layout and the rendered body of the format it was computed for (None for JSON)."""


def cache_key(data: bytes, options: LayoutOptions, model: Hashable) -> tuple[str, LayoutOptions, Hashable]:
    """The key of an upload: its bytes' SHA-256, the options (frozen, hashable) and the model."""
    return hashlib.sha256(data).hexdigest(), options, model


class ResultCache:
    """A bounded, short-lived map of keys to layouts, computed at most once while kept.

    Args:
        max_entries: layouts kept (≥ 1); the least recently used goes first.
        ttl_s: seconds a layout is kept after its computation started (> 0).
        clock: monotonic seconds (tests pass a fake one).
    """

    def __init__(
        self,
        max_entries: int = RESULT_CACHE_ENTRIES,
        ttl_s: float = RESULT_CACHE_TTL_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if max_entries < 1 or not ttl_s > 0:
            raise ValueError(f"max_entries must be ≥ 1 and ttl_s > 0, got {max_entries}, {ttl_s}")
        self.max_entries, self.ttl_s, self._clock = max_entries, ttl_s, clock
        self._entries: OrderedDict[Hashable, tuple[float, asyncio.Future[Layout]]] = OrderedDict()
        self.computed = 0
        """Computations started (misses)."""

    def __len__(self) -> int:
        return len(self._entries)

    def _live(self, key: Hashable) -> Optional[asyncio.Future[Layout]]:
        """The kept future of ``key``, refreshed as most recent; None when absent or expired."""
        found = self._entries.get(key)
        if found is None:
            return None
        if self._clock() >= found[0]:
            del self._entries[key]
            return None
        self._entries.move_to_end(key)
        return found[1]

    async def get_or_compute(self, key: Hashable, compute: Callable[[], Awaitable[Answer]]) -> tuple[Answer, bool]:
        """``(answer, computed)``: with ``computed`` the answer is ``compute()``'s own (its body is
        for the caller's format); else it is the kept layout with no body (render it)."""
        kept = self._live(key)
        if kept is not None:
            return (await asyncio.shield(kept), None), False
        future: asyncio.Future[Layout] = asyncio.get_running_loop().create_future()
        self._entries[key] = (self._clock() + self.ttl_s, future)
        while len(self._entries) > self.max_entries:
            self._entries.popitem(last=False)
        self.computed += 1
        try:
            answer = await compute()
        except BaseException as exc:
            if self._entries.get(key, (0.0, None))[1] is future:
                del self._entries[key]
            if isinstance(exc, asyncio.CancelledError):
                future.cancel()
            else:
                future.set_exception(exc)
                future.exception()  # retrieved: no "never retrieved" warning without waiters
            raise
        future.set_result(answer[0])
        return answer, True


def result_cache(state: Any) -> ResultCache:
    """The app's cache (``app.state.result_cache``), made on first use."""
    cache = getattr(state, "result_cache", None)
    if cache is None:
        cache = state.result_cache = ResultCache()
    return cache
