"""One inference per upload (``seg2reg.service.rest.result_cache``): every format of one upload, asked
one after the other or all at once, runs the network once."""

from __future__ import annotations

import asyncio
import threading
from pathlib import Path
from typing import Any, Iterator

import httpx
import pytest
from fastapi.testclient import TestClient

from seg2reg.service.rest.app import create_app
from seg2reg.service.rest.result_cache import ResultCache
from seg2reg.service.rest.settings import ServiceSettings
from tests.service.oracle_model import encode_image, random_panorama


class _NetworkCounter:
    """Wraps the predictor's network call and counts it (thread-safe: inference threads call it)."""

    def __init__(self, run: Any) -> None:
        self.run, self.calls, self._lock = run, 0, threading.Lock()

    def __call__(self, tensor: Any) -> Any:
        with self._lock:
            self.calls += 1
        return self.run(tensor)


@pytest.fixture()
def counted(oracle_model_path: Path) -> Iterator[tuple[TestClient, _NetworkCounter]]:
    settings = ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads")
    with TestClient(create_app(settings)) as client:
        predictor = client.app.state.predictor  # type: ignore[attr-defined]
        counter = _NetworkCounter(predictor._run_network)
        predictor._run_network = counter  # after the warm-up inference
        yield client, counter


def _post(client: TestClient, image: bytes, fmt: str, **form: str) -> httpx.Response:
    return client.post("/layout", files={"image": ("p.png", image, "image/png")}, data={"format": fmt, **form})


def test_three_formats_of_one_upload_run_the_network_once(counted: tuple[TestClient, _NetworkCounter]) -> None:
    client, counter = counted
    image = encode_image(random_panorama(256, seed=11))
    answers = {fmt: _post(client, image, fmt) for fmt in ("json", "overlay", "plan")}
    assert {fmt: r.status_code for fmt, r in answers.items()} == {"json": 200, "overlay": 200, "plan": 200}
    assert answers["overlay"].headers["content-type"] == "image/png"
    assert answers["plan"].headers["content-type"].startswith("image/svg+xml")
    assert counter.calls == 1
    assert _post(client, image, "json").json() == answers["json"].json()  # the same answer, again from the cache
    _post(client, image, "json", camera_height="1.4")  # other options: another layout
    _post(client, encode_image(random_panorama(256, seed=12)), "plan")  # another image: another layout
    assert counter.calls == 3


def test_formats_asked_together_wait_for_one_inference(oracle_model_path: Path) -> None:
    settings = ServiceSettings(model_path=oracle_model_path, intra_op_threads=1, inference="threads")
    app = create_app(settings)
    image = encode_image(random_panorama(256, seed=13))

    async def together() -> tuple[list[int], int]:
        async with app.router.lifespan_context(app):
            predictor = app.state.predictor
            counter = _NetworkCounter(predictor._run_network)
            predictor._run_network = counter
            transport = httpx.ASGITransport(app=app)
            async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
                files = {"image": ("p.png", image, "image/png")}
                answers = await asyncio.gather(
                    *(client.post("/layout", files=files, data={"format": f}) for f in ("json", "overlay", "plan"))
                )
            return [a.status_code for a in answers], counter.calls

    statuses, calls = asyncio.run(together())
    assert statuses == [200, 200, 200] and calls == 1


def test_the_cache_is_bounded_and_forgets_after_its_ttl() -> None:
    now = [0.0]
    cache = ResultCache(max_entries=2, ttl_s=10.0, clock=lambda: now[0])
    layout = object()

    async def answer() -> Any:
        return layout, b"body"

    async def ask(key: str) -> bool:
        return (await cache.get_or_compute(key, answer))[1]

    async def scenario() -> list[bool]:
        seen = [await ask("a"), await ask("a"), await ask("b"), await ask("c")]  # c evicts a
        seen.append(await ask("b"))  # still kept
        seen.append(await ask("a"))  # evicted: computed again
        now[0] = 11.0
        seen.append(await ask("a"))  # expired: computed again
        return seen

    assert asyncio.run(scenario()) == [True, False, True, True, False, True, True]
    assert len(cache) <= 2 and cache.computed == 5


def test_a_failed_inference_is_not_kept() -> None:
    cache = ResultCache()
    attempts = []

    async def failing() -> Any:
        attempts.append(1)
        raise ValueError("no room")

    async def scenario() -> None:
        for _ in range(2):
            with pytest.raises(ValueError, match="no room"):
                await cache.get_or_compute("k", failing)

    asyncio.run(scenario())
    assert len(attempts) == 2 and len(cache) == 0
